//! MR: saliency by graph-based manifold ranking (Yang, Zhang, Lu, Ruan and
//! Yang, CVPR 2013), then the paper's post-processing.
//!
//! Graph: superpixels, each linked to its neighbours and its neighbours'
//! neighbours, and all boundary superpixels linked to one another;
//! w_ij = exp(-d_ij / sigma^2) with d the Lab distance scaled to 0..1 over
//! the edges and sigma^2 = 0.1. Ranking f = (D - alpha W)^-1 y, alpha = 0.99.
//! Stage 1 ranks against each image side as background queries,
//! S_side = 1 - normalised f, and multiplies the four; stage 2 ranks against
//! the superpixels above the mean of stage 1 as foreground queries.
//! (The paper's optional zeroed diagonal of the ranking matrix is omitted.)

use anyhow::Result;
use opencv::core::Mat;

use super::saliency::{SaliencyPipeline, SparseSym, normalise};
use super::superpixels::Superpixels;
use super::{Detector, Marker};
use crate::config::DetectorConfig;

const ALPHA: f64 = 0.99;
const SIGMA2: f64 = 0.1;

pub struct SaliencyMr(SaliencyPipeline);

impl SaliencyMr {
    pub fn new(c: &DetectorConfig) -> Self {
        Self(SaliencyPipeline::new(c))
    }
}

/// Per-superpixel MR saliency, 0..1.
pub fn mr_saliency(sp: &Superpixels) -> Vec<f64> {
    let n = sp.len();
    let mut edges: Vec<Vec<usize>> = sp
        .neighbours
        .iter()
        .enumerate()
        .map(|(i, near)| {
            let mut e = near.clone();
            for &j in near {
                e.extend(sp.neighbours[j].iter().copied().filter(|&k| k != i));
            }
            e
        })
        .collect();
    let boundary = sp.boundary();
    for &i in &boundary {
        edges[i].extend(boundary.iter().copied().filter(|&j| j != i));
    }
    for e in &mut edges {
        e.sort_unstable();
        e.dedup();
    }
    let dmax = edges
        .iter()
        .enumerate()
        .flat_map(|(i, e)| e.iter().map(move |&j| (i, j)))
        .map(|(i, j)| sp.colour_distance(i, j))
        .fold(1e-9, f64::max);
    let mut a = SparseSym::with_rows(n);
    for (i, e) in edges.iter().enumerate() {
        let w: Vec<(usize, f64)> = e
            .iter()
            .map(|&j| (j, (-(sp.colour_distance(i, j) / dmax) / SIGMA2).exp()))
            .collect();
        let degree: f64 = w.iter().map(|&(_, w)| w).sum();
        a.push_row(
            degree.max(1e-9),
            w.into_iter().map(|(j, w)| (j, -ALPHA * w)),
        );
    }
    // The four side queries share the matrix: one lockstep solve.
    let mut y = vec![[0.0; 4]; n];
    for (k, side) in sp.sides.iter().enumerate() {
        for &i in side {
            y[i][k] = 1.0;
        }
    }
    let f4 = a.solve_many(&y);
    let mut stage1 = vec![1.0; n];
    for k in 0..4 {
        let mut f: Vec<f64> = f4.iter().map(|v| v[k]).collect();
        normalise(&mut f);
        for (s, fi) in stage1.iter_mut().zip(&f) {
            *s *= 1.0 - fi;
        }
    }
    let mean = stage1.iter().sum::<f64>() / n.max(1) as f64;
    let y: Vec<f64> = stage1
        .iter()
        .map(|&s| if s > mean { 1.0 } else { 0.0 })
        .collect();
    let mut f = a.solve(&y);
    normalise(&mut f);
    f
}

impl Detector for SaliencyMr {
    fn detect(&mut self, frame: &Mat) -> Result<Option<Marker>> {
        self.0.detect(frame, mr_saliency)
    }

    fn name(&self) -> &'static str {
        "mr"
    }
}
