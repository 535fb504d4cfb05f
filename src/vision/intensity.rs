//! Intensity only (the method of the paper's ref. [32]): threshold P, take
//! the contour with the largest area, centroid by moments (Eqs. 1-2). No
//! gradient and no colour check, so a specular highlight larger than the
//! spot wins and a frame without a spot but with a highlight reports one:
//! that is the baseline the paper improves on.

use anyhow::Result;
use opencv::core::{Mat, Rect};
use opencv::prelude::*;

use super::candidates::{self, CoarseSearch, Region, Weights, grow};
use super::frame::to_bgr8;
use super::{Detector, Marker};
use crate::config::DetectorConfig;

pub struct Intensity {
    weights: Weights,
    morph_kernel_px: u32,
    min_area_px: f64,
    kernel: Option<Mat>,
    coarse: CoarseSearch,
}

impl Intensity {
    pub fn new(c: &DetectorConfig) -> Self {
        Self {
            weights: Weights::new(c.lambda, c.mu, c.intensity_threshold),
            morph_kernel_px: c.morph_kernel_px,
            min_area_px: c.min_area_px,
            kernel: None,
            coarse: CoarseSearch::default(),
        }
    }
}

impl Detector for Intensity {
    fn detect(&mut self, frame: &Mat) -> Result<Option<Marker>> {
        let Some(bgr) = to_bgr8(frame)? else {
            return Ok(None);
        };
        let (width, height) = (bgr.cols(), bgr.rows());
        let kernel = match &self.kernel {
            Some(k) => k,
            None => self
                .kernel
                .insert(candidates::kernel(self.morph_kernel_px)?),
        };
        let data = bgr.data_bytes()?;
        let full = Rect::new(0, 0, width, height);
        let mut best: Option<Region> = None;
        for blob in self.coarse.find(data, width, full, &self.weights) {
            // Opening keeps a subset of the bright pixels and closing with a
            // square kernel never leaves their bounding box, so a blob's
            // region is no larger than its (block-aligned) rectangle: a blob
            // whose rectangle cannot beat the best area so far is skipped
            // (most blobs are small highlights; each costs an OpenCV
            // morphology and contour pass).
            let bound = f64::from(blob.rect.width) * f64::from(blob.rect.height);
            if best.as_ref().is_some_and(|b| bound <= b.area) {
                continue;
            }
            let window = grow(blob.rect, 4, width, height);
            let found = candidates::window_regions(
                data,
                width,
                window,
                &self.weights,
                kernel,
                self.min_area_px,
            )?;
            for region in found.regions {
                if best.as_ref().is_none_or(|b| region.area > b.area) {
                    best = Some(region);
                }
            }
        }
        Ok(best.map(|r| Marker {
            u: r.u,
            v: r.v,
            area: r.area,
            bbox: r.rect,
            contour: r.contour,
            score: r.area,
        }))
    }

    fn name(&self) -> &'static str {
        "intensity"
    }
}
