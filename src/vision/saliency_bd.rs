//! Placeholder; implemented in the next commit.

use anyhow::{Result, bail};
use opencv::core::Mat;

use super::{Detector, Marker};
use crate::config::DetectorConfig;

pub struct SaliencyBd;

impl SaliencyBd {
    pub fn new(_c: &DetectorConfig) -> Self {
        Self
    }
}

impl Detector for SaliencyBd {
    fn detect(&mut self, _frame: &Mat) -> Result<Option<Marker>> {
        bail!("bd: not implemented yet")
    }

    fn name(&self) -> &'static str {
        "bd"
    }
}
