//! Placeholder; implemented in the next commit.

use anyhow::{Result, bail};
use opencv::core::Mat;

use super::{Detector, Marker};
use crate::config::DetectorConfig;

pub struct SaliencyMr;

impl SaliencyMr {
    pub fn new(_c: &DetectorConfig) -> Self {
        Self
    }
}

impl Detector for SaliencyMr {
    fn detect(&mut self, _frame: &Mat) -> Result<Option<Marker>> {
        bail!("mr: not implemented yet")
    }

    fn name(&self) -> &'static str {
        "mr"
    }
}
