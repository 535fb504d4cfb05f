//! BD: saliency optimisation from robust background detection (Zhu, Liang,
//! Wei and Sun, CVPR 2014), then the paper's post-processing.
//!
//! On the superpixel adjacency graph with edge weight = Lab distance:
//! geodesic distances d_geo (all pairs, see [`all_geodesic`]); Area(p) = sum_i exp(-d_geo^2 /
//! (2 sigma_clr^2)), Len_bnd(p) the same sum over boundary superpixels,
//! BndCon = Len_bnd / sqrt(Area); background weight w_bg = 1 - exp(-BndCon^2
//! / (2 sigma_bnd^2)); foreground weight w_fg = sum_i d_app(p, i)
//! exp(-d_spa^2 / (2 sigma_spa^2)) w_bg(i) (background-weighted contrast).
//! Saliency s minimises sum w_bg s^2 + sum w_fg (s - 1)^2 + sum_adjacent w_ij
//! (s_i - s_j)^2 with w_ij = exp(-d_app^2 / (2 sigma_clr^2)) + mu, i.e.
//! solves (diag(w_bg + w_fg) + L) s = w_fg. sigma_clr = 10, sigma_bnd = 1,
//! sigma_spa = 0.25, mu = 0.1, as in the paper.

use anyhow::Result;
use opencv::core::Mat;

use super::saliency::{SaliencyPipeline, SparseSym, normalise};
use super::superpixels::Superpixels;
use super::{Detector, Marker};
use crate::config::DetectorConfig;

const SIGMA_CLR: f64 = 10.0;
const SIGMA_BND: f64 = 1.0;
const SIGMA_SPA: f64 = 0.25;
const MU: f64 = 0.1;

pub struct SaliencyBd(SaliencyPipeline);

impl SaliencyBd {
    pub fn new(c: &DetectorConfig) -> Self {
        Self(SaliencyPipeline::new(c))
    }
}

/// Geodesic distances are kept in fixed point, this many steps per Lab unit,
/// in bytes (up to [`GEO_CAP`]): an edge's rounding error (at most 0.1 Lab
/// unit) is far below sigma_clr = 10, and byte lanes make the row
/// relaxation twice as wide as 16-bit ones (with native unsigned byte min
/// and saturating add on every x86-64).
const GEO_SCALE: f64 = 5.0;
/// Beyond this fixed-point distance a superpixel's weight exp(-d^2 /
/// (2 sigma_clr^2)) is taken as 0 (it is below exp(-12.5) = 4e-6 there).
const GEO_FAR_Q: usize = (5.0 * SIGMA_CLR * GEO_SCALE) as usize;
/// Distances are clamped here ("far"): pairs that far apart stop changing
/// as soon as any path is found, so the sweeps end sooner.
const GEO_CAP: u8 = GEO_FAR_Q as u8 + 1;

/// Geodesic distances between all pairs of superpixels over the adjacency
/// graph (edge length = Lab distance), fixed point, clamped at
/// [`GEO_CAP`]; row i holds the distances from i (the matrix is symmetric).
///
/// Why not Dijkstra from every superpixel (n ~ 1000 searches per frame):
/// a priority queue's unpredictable branches cost tens of cycles per edge,
/// and that was most of BD's time. Here every row is relaxed against its
/// neighbours' rows at once, d_i = min(d_i, d_j + w_ij) element-wise over
/// all sources, which is branch-free and vectorised; rows are swept in
/// label order and then in reverse (Gauss-Seidel, a relaxed row is used at
/// once), until a sweep changes nothing. The fixed point reached is the
/// exact shortest-path metric (of the rounded weights), as Bellman-Ford's.
fn all_geodesic(sp: &Superpixels) -> Vec<u8> {
    let n = sp.len();
    let edges: Vec<Vec<(usize, u8)>> = sp
        .neighbours
        .iter()
        .enumerate()
        .map(|(i, near)| {
            near.iter()
                .map(|&j| {
                    let q = (sp.colour_distance(i, j) * GEO_SCALE).round();
                    (j, q.min(f64::from(GEO_CAP)) as u8)
                })
                .collect()
        })
        .collect();
    let mut d = vec![GEO_CAP; n * n];
    for i in 0..n {
        d[i * n + i] = 0;
    }
    let row_sum = |r: &[u8]| r.iter().map(|&v| u64::from(v)).sum::<u64>();
    let mut sums: Vec<u64> = d.chunks_exact(n.max(1)).map(row_sum).collect();
    let mut row = vec![0u8; n];
    // Sweep orders: labels (SLIC numbers superpixels row by row) forwards and
    // backwards, then by column forwards and backwards; a path that runs
    // mostly down or across the image is then relaxed in one sweep.
    let mut by_column: Vec<usize> = (0..n).collect();
    by_column.sort_by(|&a, &b| {
        let (pa, pb) = (sp.xy[a], sp.xy[b]);
        (pa[0], pa[1])
            .partial_cmp(&(pb[0], pb[1]))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    // A shortest path needs at most n - 1 edges; each sweep extends every
    // path by at least one, so this bound is never reached in practice.
    // Row i needs relaxing again only if a neighbour's row changed since i
    // was last relaxed (late sweeps touch few rows): `changed_at[j]` and
    // `relaxed_at[i]` are step numbers.
    let mut changed_at = vec![1usize; n];
    let mut relaxed_at = vec![0usize; n];
    let mut step = 1;
    for sweep in 0..n.max(1) {
        let mut changed = false;
        for k in 0..n {
            let i = match sweep % 4 {
                0 => k,
                1 => n - 1 - k,
                2 => by_column[k],
                _ => by_column[n - 1 - k],
            };
            if edges[i]
                .iter()
                .all(|&(j, _)| changed_at[j] <= relaxed_at[i])
            {
                continue;
            }
            step += 1;
            relaxed_at[i] = step;
            row.copy_from_slice(&d[i * n..(i + 1) * n]);
            for &(j, w) in &edges[i] {
                let other = &d[j * n..(j + 1) * n];
                for (a, &b) in row.iter_mut().zip(other) {
                    *a = (*a).min(b.saturating_add(w).min(GEO_CAP));
                }
            }
            let sum = row_sum(&row);
            // Distances only decrease, so an unchanged sum is an unchanged row.
            if sum != sums[i] {
                sums[i] = sum;
                changed = true;
                changed_at[i] = step;
                d[i * n..(i + 1) * n].copy_from_slice(&row);
            }
        }
        if !changed {
            break;
        }
    }
    d
}

/// Number of entries of the spatial-weight table over squared distance 0..2
/// (the diagonal of the unit square).
const SPA_TABLE: usize = 4096;

/// Per-superpixel BD saliency, 0..1.
pub fn bd_saliency(sp: &Superpixels) -> Vec<f64> {
    let n = sp.len();
    let mut on_boundary = vec![false; n];
    for i in sp.boundary() {
        on_boundary[i] = true;
    }
    // exp(-d^2 / (2 sigma_clr^2)) for every fixed-point geodesic distance.
    let span: Vec<f64> = (0..=GEO_FAR_Q)
        .map(|q| {
            let d = q as f64 / GEO_SCALE;
            (-d * d / (2.0 * SIGMA_CLR * SIGMA_CLR)).exp()
        })
        .chain(std::iter::once(0.0))
        .collect();
    let geo = all_geodesic(sp);
    let mut w_bg = vec![0.0; n];
    for (p, bg) in w_bg.iter_mut().enumerate() {
        let (mut area, mut len) = (0.0, 0.0);
        for (i, &q) in geo[p * n..(p + 1) * n].iter().enumerate() {
            let s = span[usize::from(q)];
            area += s;
            if on_boundary[i] {
                len += s;
            }
        }
        let bnd_con = len / f64::max(area, 1e-12).sqrt();
        *bg = 1.0 - (-bnd_con * bnd_con / (2.0 * SIGMA_BND * SIGMA_BND)).exp();
    }
    // Background-weighted contrast, over unordered pairs (every term is
    // symmetric in p and i, so each pair is evaluated once), with the spatial
    // Gaussian from a table: n^2 / 2 exponentials were the bulk of this step.
    let spa_table: Vec<f64> = (0..=SPA_TABLE + 1)
        .map(|k| {
            let d2 = 2.0 * k as f64 / SPA_TABLE as f64;
            (-d2 / (2.0 * SIGMA_SPA * SIGMA_SPA)).exp()
        })
        .collect();
    let spa = |d2: f64| {
        let t = d2 * (SPA_TABLE as f64 / 2.0);
        let k = (t as usize).min(SPA_TABLE);
        let f = (t - k as f64).clamp(0.0, 1.0);
        spa_table[k] + f * (spa_table[k + 1] - spa_table[k])
    };
    let mut w_fg = vec![0.0; n];
    for p in 0..n {
        let (xp, lp) = (sp.xy[p], sp.lab[p]);
        let mut ctr = 0.0;
        for i in p + 1..n {
            let (xi, li) = (sp.xy[i], sp.lab[i]);
            let (dx, dy) = (xp[0] - xi[0], xp[1] - xi[1]);
            let w_spa = spa(dx * dx + dy * dy);
            let (dl, da, db) = (lp[0] - li[0], lp[1] - li[1], lp[2] - li[2]);
            let w = (dl * dl + da * da + db * db).sqrt() * w_spa;
            ctr += w * w_bg[i];
            w_fg[i] += w * w_bg[p];
        }
        w_fg[p] += ctr;
    }
    normalise(&mut w_fg);
    let mut a = SparseSym::with_rows(n);
    for i in 0..n {
        let w: Vec<(usize, f64)> = sp.neighbours[i]
            .iter()
            .map(|&j| {
                let d = sp.colour_distance(i, j);
                (j, (-d * d / (2.0 * SIGMA_CLR * SIGMA_CLR)).exp() + MU)
            })
            .collect();
        let degree: f64 = w.iter().map(|&(_, w)| w).sum();
        a.push_row(
            w_bg[i] + w_fg[i] + degree,
            w.into_iter().map(|(j, w)| (j, -w)),
        );
    }
    let mut s = a.solve(&w_fg);
    normalise(&mut s);
    s
}

impl Detector for SaliencyBd {
    fn detect(&mut self, frame: &Mat) -> Result<Option<Marker>> {
        self.0.detect(frame, bd_saliency)
    }

    fn name(&self) -> &'static str {
        "bd"
    }
}
