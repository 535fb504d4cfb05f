//! BD: saliency optimisation from robust background detection (Zhu, Liang,
//! Wei and Sun, CVPR 2014), then the paper's post-processing.
//!
//! On the superpixel adjacency graph with edge weight = Lab distance:
//! geodesic distances d_geo (Dijkstra); Area(p) = sum_i exp(-d_geo^2 /
//! (2 sigma_clr^2)), Len_bnd(p) the same sum over boundary superpixels,
//! BndCon = Len_bnd / sqrt(Area); background weight w_bg = 1 - exp(-BndCon^2
//! / (2 sigma_bnd^2)); foreground weight w_fg = sum_i d_app(p, i)
//! exp(-d_spa^2 / (2 sigma_spa^2)) w_bg(i) (background-weighted contrast).
//! Saliency s minimises sum w_bg s^2 + sum w_fg (s - 1)^2 + sum_adjacent w_ij
//! (s_i - s_j)^2 with w_ij = exp(-d_app^2 / (2 sigma_clr^2)) + mu, i.e.
//! solves (diag(w_bg + w_fg) + L) s = w_fg. sigma_clr = 10, sigma_bnd = 1,
//! sigma_spa = 0.25, mu = 0.1, as in the paper.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use anyhow::Result;
use opencv::core::Mat;

use super::frame::to_bgr8;
use super::saliency::{SparseSym, marker_from_saliency, normalise};
use super::superpixels::{Superpixels, segment};
use super::{Detector, Marker};
use crate::config::DetectorConfig;

const SIGMA_CLR: f64 = 10.0;
const SIGMA_BND: f64 = 1.0;
const SIGMA_SPA: f64 = 0.25;
const MU: f64 = 0.1;
/// Geodesic searches stop at this distance: a superpixel farther away adds
/// less than exp(-6) = 0.25% of a near one to Area and Len_bnd.
const GEO_CUTOFF: f64 = 3.5 * SIGMA_CLR;

pub struct SaliencyBd {
    downsample: u32,
    region: u32,
    threshold: f64,
    min_area_px: f64,
}

impl SaliencyBd {
    pub fn new(c: &DetectorConfig) -> Self {
        Self {
            downsample: c.saliency_downsample,
            region: c.superpixel_size_px,
            threshold: c.saliency_threshold,
            min_area_px: c.min_area_px,
        }
    }
}

#[derive(PartialEq)]
struct Item(f64, usize);

impl Eq for Item {}

impl PartialOrd for Item {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Item {
    // Reversed: BinaryHeap is a max-heap, Dijkstra wants the smallest.
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0)
    }
}

/// Geodesic distances from `src` over `edges` (neighbour, Lab distance),
/// exact up to [`GEO_CUTOFF`]; farther superpixels may be left at a larger
/// distance or infinity, where their weight is negligible anyway.
fn geodesic(
    edges: &[Vec<(usize, f64)>],
    src: usize,
    dist: &mut [f64],
    heap: &mut BinaryHeap<Item>,
) {
    dist.fill(f64::INFINITY);
    dist[src] = 0.0;
    heap.clear();
    heap.push(Item(0.0, src));
    while let Some(Item(d, i)) = heap.pop() {
        if d > dist[i] {
            continue;
        }
        if d > GEO_CUTOFF {
            break;
        }
        for &(j, w) in &edges[i] {
            let nd = d + w;
            if nd < dist[j] {
                dist[j] = nd;
                heap.push(Item(nd, j));
            }
        }
    }
}

/// Per-superpixel BD saliency, 0..1.
pub fn bd_saliency(sp: &Superpixels) -> Vec<f64> {
    let n = sp.len();
    let mut on_boundary = vec![false; n];
    for i in sp.boundary() {
        on_boundary[i] = true;
    }
    let edges: Vec<Vec<(usize, f64)>> = sp
        .neighbours
        .iter()
        .enumerate()
        .map(|(i, near)| {
            near.iter()
                .map(|&j| (j, sp.colour_distance(i, j)))
                .collect()
        })
        .collect();
    let mut dist = vec![0.0; n];
    let mut heap = BinaryHeap::new();
    let mut w_bg = vec![0.0; n];
    for (p, bg) in w_bg.iter_mut().enumerate() {
        geodesic(&edges, p, &mut dist, &mut heap);
        let (mut area, mut len) = (0.0, 0.0);
        for (i, d) in dist.iter().enumerate() {
            let s = if d.is_finite() {
                (-d * d / (2.0 * SIGMA_CLR * SIGMA_CLR)).exp()
            } else {
                0.0
            };
            area += s;
            if on_boundary[i] {
                len += s;
            }
        }
        let bnd_con = len / area.max(1e-12).sqrt();
        *bg = 1.0 - (-bnd_con * bnd_con / (2.0 * SIGMA_BND * SIGMA_BND)).exp();
    }
    let mut w_fg = vec![0.0; n];
    for (p, fg) in w_fg.iter_mut().enumerate() {
        let mut ctr = 0.0;
        for (i, bg) in w_bg.iter().enumerate() {
            let dx = sp.xy[p][0] - sp.xy[i][0];
            let dy = sp.xy[p][1] - sp.xy[i][1];
            let w_spa = (-(dx * dx + dy * dy) / (2.0 * SIGMA_SPA * SIGMA_SPA)).exp();
            ctr += sp.colour_distance(p, i) * w_spa * bg;
        }
        *fg = ctr;
    }
    normalise(&mut w_fg);
    let mut a = SparseSym::new(n);
    for i in 0..n {
        let mut degree = 0.0;
        for &j in &sp.neighbours[i] {
            let d = sp.colour_distance(i, j);
            let w = (-d * d / (2.0 * SIGMA_CLR * SIGMA_CLR)).exp() + MU;
            degree += w;
            a.off[i].push((j, -w));
        }
        a.diag[i] = w_bg[i] + w_fg[i] + degree;
    }
    let mut s = a.solve(&w_fg);
    normalise(&mut s);
    s
}

impl Detector for SaliencyBd {
    fn detect(&mut self, frame: &Mat) -> Result<Option<Marker>> {
        let Some(bgr) = to_bgr8(frame)? else {
            return Ok(None);
        };
        let Some((_, sp)) = segment(&bgr, self.downsample, self.region)? else {
            return Ok(None);
        };
        if sp.len() < 2 {
            return Ok(None);
        }
        let s = bd_saliency(&sp);
        let f2 = f64::from(self.downsample * self.downsample);
        marker_from_saliency(
            &sp,
            &s,
            self.threshold,
            self.min_area_px / f2,
            self.downsample,
        )
    }

    fn name(&self) -> &'static str {
        "bd"
    }
}
