//! Stage 2 of the spot score ([`super`]): the region of P grown from a
//! stage-1 peak on the half image, its features and the forest's score.

use opencv::core::Rect;
use opencv::prelude::*;

use super::{
    CLIPPED, LINEAR, MAX_REGION_PX, Peak, RETRY_ELONGATION, RING_REACH, STAGE2, SpotSearch,
};
use crate::vision::boost::Forest;

/// Histograms of P and of the three colour bytes over a set of pixels.
struct Levels {
    p: [u32; 256],
    colour: [[u32; 256]; 3],
    n: usize,
}

impl Default for Levels {
    fn default() -> Self {
        Self {
            p: [0; 256],
            colour: [[0; 256]; 3],
            n: 0,
        }
    }
}

impl Levels {
    fn add(&mut self, p: u8, bgr: &[u8]) {
        self.p[usize::from(p)] += 1;
        for (h, &v) in self.colour.iter_mut().zip(bgr) {
            h[usize::from(v)] += 1;
        }
        self.n += 1;
    }

    /// The value of rank n / 2 in `hist` (the upper median, as
    /// `select_nth_unstable(n / 2)` picks).
    fn median(&self, hist: &[u32; 256]) -> u8 {
        let mid = self.n / 2;
        let mut below = 0usize;
        for (v, &c) in hist.iter().enumerate() {
            below += c as usize;
            if below > mid {
                return v as u8;
            }
        }
        u8::MAX
    }
}

/// A stage-2 candidate: region of P on the half image.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Region centroid, full-resolution pixels of the whole frame.
    pub u: f64,
    pub v: f64,
    /// The peak the region grew from (its brightest pixel on the half
    /// image), full-resolution pixels of the whole frame.
    pub peak_u: f64,
    pub peak_v: f64,
    /// Equivalent radius of the half-image region, full-resolution pixels.
    pub radius: f64,
    /// Peak P and tissue P.
    pub peak: f64,
    pub tissue: f64,
    pub features: [f64; STAGE2],
    pub logit: f64,
}

/// A region grown on the half image: size, centroid, second moments
/// (with a pixel's own variance), bounding box and red-clipped pixels.
#[derive(Debug, Clone, Copy)]
struct Flood {
    n: f64,
    cx: f64,
    cy: f64,
    vxx: f64,
    vyy: f64,
    vxy: f64,
    bbox: (i32, i32, i32, i32),
    sat: u32,
}

impl Flood {
    /// Ratio of the principal axes (1 for a disc).
    fn elongation(&self) -> f64 {
        if self.n < 3.0 {
            return 1.0;
        }
        let tr = self.vxx + self.vyy;
        let det = (self.vxx * self.vyy - self.vxy * self.vxy).max(1e-9);
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        ((tr / 2.0 + disc) / (tr / 2.0 - disc).max(1e-9)).sqrt()
    }
}

impl SpotSearch {
    /// The 8-connected region of half-image pixels with P >= `level` grown
    /// from (sx, sy) within +-40 half pixels, marked with a new stamp in
    /// `mark`; `None` when it exceeds [`MAX_REGION_PX`] (not a compact
    /// spot: bright tissue, a large highlight).
    fn flood(&mut self, sx: i32, sy: i32, level: u8) -> Option<Flood> {
        const REACH: i32 = 40;
        let (hw, hh) = self.size();
        let p = self.p.data_bytes().ok()?;
        let bgr = self.half.data_bytes().ok()?;
        let (wx0, wy0) = ((sx - REACH).max(0), (sy - REACH).max(0));
        let (wx1, wy1) = ((sx + REACH + 1).min(hw), (sy + REACH + 1).min(hh));
        self.mark.resize((hw * hh) as usize, 0);
        let seed = (sy * hw + sx) as usize;
        if self
            .overflowed
            .iter()
            .any(|&(st, l)| st == self.mark[seed] && l >= level)
        {
            return None;
        }
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.overflowed.clear();
            self.stamp = 1;
        }
        let stamp = self.stamp;
        let mark = &mut self.mark;
        // Scanline fill: each popped seed is extended to its whole run on
        // its row, then one seed per run of fillable pixels is pushed for
        // the rows above and below (from one pixel left of the run to one
        // right: 8-connected). The first seed is taken whatever its level.
        let fillable = |mark: &[u16], i: usize| mark[i] != stamp && p[i] >= level;
        self.stack.clear();
        self.stack.push((sx, sy));
        let (mut n, mut mx, mut my, mut mxx, mut myy, mut mxy) =
            (0i64, 0i64, 0i64, 0i64, 0i64, 0i64);
        let (mut bx0, mut by0, mut bx1, mut by1) = (sx, sy, sx, sy);
        let mut sat = 0u32;
        while let Some((x, y)) = self.stack.pop() {
            let row = y * hw;
            if mark[(row + x) as usize] == stamp {
                continue;
            }
            let (mut l, mut r) = (x, x);
            while l > wx0 && fillable(mark, (row + l - 1) as usize) {
                l -= 1;
            }
            while r + 1 < wx1 && fillable(mark, (row + r + 1) as usize) {
                r += 1;
            }
            for xi in l..=r {
                let i = (row + xi) as usize;
                mark[i] = stamp;
                let (fx, fy) = (i64::from(xi), i64::from(y));
                mx += fx;
                mxx += fx * fx;
                mxy += fx * fy;
                sat += u32::from(bgr[i * 3 + 2] >= CLIPPED);
            }
            let len = i64::from(r - l + 1);
            n += len;
            my += len * i64::from(y);
            myy += len * i64::from(y) * i64::from(y);
            if n as f64 > MAX_REGION_PX {
                self.overflowed.push((stamp, level));
                return None;
            }
            (bx0, by0, bx1, by1) = (bx0.min(l), by0.min(y), bx1.max(r), by1.max(y));
            for ny in [y - 1, y + 1] {
                if ny < wy0 || ny >= wy1 {
                    continue;
                }
                let (mut xi, end) = ((l - 1).max(wx0), (r + 1).min(wx1 - 1));
                while xi <= end {
                    if fillable(mark, (ny * hw + xi) as usize) {
                        self.stack.push((xi, ny));
                        while xi <= end && fillable(mark, (ny * hw + xi) as usize) {
                            xi += 1;
                        }
                    } else {
                        xi += 1;
                    }
                }
            }
        }
        // Integer sums are exact; the moments are taken in f64.
        let [n, mx, my, mxx, myy, mxy] = [n, mx, my, mxx, myy, mxy].map(|v| v as f64);
        let (cx, cy) = (mx / n, my / n);
        Some(Flood {
            n,
            cx,
            cy,
            vxx: mxx / n - cx * cx + 0.08,
            vyy: myy / n - cy * cy + 0.08,
            vxy: mxy / n - cx * cy,
            bbox: (bx0, by0, bx1, by1),
            sat,
        })
    }

    /// Stage 2 for one peak: the region of P above half-way between its
    /// peak and the tissue (or three quarters, see below), and its
    /// features; `None` when no compact region grows or the tissue ring
    /// holds no pixel.
    pub fn stage2(
        &mut self,
        peak: &Peak,
        gradient_threshold: i32,
        model: &Forest,
    ) -> Option<Candidate> {
        let (hw, hh) = self.size();
        // The brightest pixel next to the maximum of C seeds the region.
        let (mut sx, mut sy, mut pk) = (peak.x, peak.y, 0u8);
        {
            let p = self.p.data_bytes().ok()?;
            for y in (peak.y - 1).max(0)..=(peak.y + 1).min(hh - 1) {
                for x in (peak.x - 1).max(0)..=(peak.x + 1).min(hw - 1) {
                    let v = p[(y * hw + x) as usize];
                    if v > pk {
                        (sx, sy, pk) = (x, y, v);
                    }
                }
            }
        }
        let pkf = f64::from(pk);
        // The paper's binary image of P at a level relative to the spot:
        // half-way between peak and tissue (at most 220, so a clipped core
        // keeps its halo), never below a quarter of the way (bright tissue
        // would otherwise flood in). A region that floods beyond a spot's
        // size or runs into a neighbour (elongated) is grown again at
        // three quarters of the way: the spot's core without the neighbour.
        let at = |f: f64| {
            (peak.tissue + f * (pkf - peak.tissue))
                .ceil()
                .clamp(0.0, 255.0) as u8
        };
        let half_way = ((0.5 * (pkf + peak.tissue)).min(220.0).ceil() as u8).max(at(0.25));
        let region = match self.flood(sx, sy, half_way) {
            Some(r) if r.elongation() <= RETRY_ELONGATION => r,
            _ => self.flood(sx, sy, at(0.75))?,
        };
        let Flood {
            n,
            cx,
            cy,
            bbox: (bx0, by0, bx1, by1),
            sat,
            ..
        } = region;
        let elong = region.elongation();
        let stamp = self.stamp;
        let mark = &self.mark;
        let p = self.p.data_bytes().ok()?;
        let bgr = self.half.data_bytes().ok()?;
        let lin = &*LINEAR;
        let (bw, bh) = (bx1 - bx0 + 1, by1 - by0 + 1);
        let fill = n / f64::from(bw * bh);
        let r = (n / std::f64::consts::PI).sqrt();
        let r0 = r.max(1.0);
        // Rings around the centroid: halo 1 [r0, 2 r0 + 1), halo 2
        // [2 r0 + 1, 3 r0 + 2), tissue [3 r0 + 2, 4.5 r0 + 4).
        // (all capped at RING_REACH half pixels), in one pass with a stride
        // that keeps about 1600 pixels.
        let outer = (4.5 * r0 + 4.0).min(RING_REACH);
        let reach = outer.ceil() as i32;
        let (rx0, ry0) = (((cx as i32) - reach).max(0), ((cy as i32) - reach).max(0));
        let (rx1, ry1) = (
            ((cx as i32) + reach + 1).min(hw),
            ((cy as i32) + reach + 1).min(hh),
        );
        let area = f64::from((rx1 - rx0) * (ry1 - ry0));
        let step = ((area / 1600.0).sqrt().floor() as usize).max(1);
        let bands = [
            (r0 * r0, (2.0 * r0 + 1.0).powi(2)),
            ((2.0 * r0 + 1.0).powi(2), (3.0 * r0 + 2.0).powi(2)),
            ((3.0 * r0 + 2.0).min(outer - 1.0).powi(2), outer * outer),
        ];
        // The tissue band's P and colour bytes as histograms: their
        // medians without sorting (the linear colour's median is the
        // linear value of the byte's median, LINEAR being monotonic).
        let mut tis = Levels::default();
        // Per halo band: sum of P, count, sum of linear colour, count.
        let mut acc = [(0.0f64, 0u32, [0.0f64; 3], 0u32); 2];
        for y in (ry0..ry1).step_by(step) {
            let dy2 = (f64::from(y) - cy).powi(2);
            // The region's own pixels lie in its bounding box: outside it
            // the (cache-cold) marks need not be read.
            let row_in_box = (by0..=by1).contains(&y);
            for x in (rx0..rx1).step_by(step) {
                let d2 = (f64::from(x) - cx).powi(2) + dy2;
                if d2 < bands[0].0 || d2 >= outer * outer {
                    continue;
                }
                let i = (y * hw + x) as usize;
                if row_in_box && (bx0..=bx1).contains(&x) && mark[i] == stamp {
                    continue;
                }
                let q = &bgr[i * 3..i * 3 + 3];
                if d2 >= bands[2].0 {
                    tis.add(p[i], q);
                    continue;
                }
                let Some(k) = (0..2).find(|&k| d2 < bands[k].1) else {
                    continue;
                };
                let a = &mut acc[k];
                a.0 += f64::from(p[i]);
                a.1 += 1;
                if q[0].max(q[1]) < CLIPPED {
                    a.3 += 1;
                    for ch in 0..3 {
                        a.2[ch] += f64::from(lin[usize::from(q[ch])]);
                    }
                }
            }
        }
        if tis.n < 8 {
            return None;
        }
        let tcol = [0, 1, 2].map(|ch| f64::from(lin[usize::from(tis.median(&tis.colour[ch]))]));
        let tp = f64::from(tis.median(&tis.p));
        // The tissue's own texture: a spot stands out of it, a texture peak
        // does not (mean absolute deviation of the tissue band's P).
        let texture = tis
            .p
            .iter()
            .enumerate()
            .map(|(v, &c)| f64::from(c) * (v as f64 - tp).abs())
            .sum::<f64>()
            / tis.n as f64;
        let ring = |k: usize| -> (f64, f64, f64) {
            let (ps, pn, cs, cn) = acc[k];
            if pn == 0 {
                return (0.0, 0.0, 0.0);
            }
            let glow = (ps / f64::from(pn) - tp) / (pkf - tp).max(1.0);
            if cn < 2 {
                return (0.0, 0.0, glow);
            }
            let a = [0, 1, 2].map(|ch| cs[ch] / f64::from(cn) - tcol[ch]);
            let red = a[2] / (a[0].abs() + a[1].abs() + a[2].abs() + 1e-4);
            let rg = (a[2] - a[1].max(a[0])) / (tcol[0].max(tcol[1]).max(tcol[2]) + 0.02);
            (red, rg, glow)
        };
        let (rr1, rg1, glow1) = ring(0);
        let (rr2, rg2, glow2) = ring(1);
        let bbox = Rect::new(bx0, by0, bw, bh);
        // The paper's mean gradient, read on a grid of at most ~400 points.
        let gstep = ((f64::from(bw * bh) / 400.0).sqrt().floor() as usize).max(1);
        let grad = crate::vision::intensity_gradient::mean_gradient(
            bgr,
            hw,
            hh,
            bbox,
            gradient_threshold,
            gstep,
        ) / 255.0;
        let tred = tcol[2] / (tcol[0] + tcol[1] + tcol[2] + 1e-4);
        let features = [
            peak.rank,
            pkf - tp,
            r,
            elong,
            fill,
            f64::from(sat) / n,
            rr1,
            rr2,
            rg1,
            rg2,
            glow1,
            glow2,
            grad,
            tred,
            tp,
            (pkf - tp) / (255.0 - tp).max(1.0),
            (pkf - tp) / (texture + 2.0),
        ];
        let (ox, oy) = self.origin;
        Some(Candidate {
            u: f64::from(ox) + 2.0 * cx + 0.5,
            v: f64::from(oy) + 2.0 * cy + 0.5,
            peak_u: f64::from(ox + 2 * sx) + 0.5,
            peak_v: f64::from(oy + 2 * sy) + 0.5,
            radius: 2.0 * r,
            peak: pkf,
            tissue: tp,
            features,
            logit: model.logit(&features),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::candidates::Weights;
    use crate::vision::spot::tests::random_frame;
    use opencv::core::Rect;

    /// A search prepared on a seeded random 160 x 120 frame.
    fn prepared_random_search() -> SpotSearch {
        let (w, h) = (160, 120);
        let img = random_frame(w, h, 5);
        let mut s = SpotSearch::default();
        assert!(
            s.prepare(&img, Rect::new(0, 0, w, h), &Weights::new(0.6, 0.4, 220.0))
                .expect("prepare")
        );
        s
    }

    /// The scanline flood grows exactly the 8-connected region within its
    /// window that a plain pixel-by-pixel fill grows, and a seed inside a
    /// region that already overflowed at the same level is not grown again.
    #[test]
    fn the_scanline_flood_is_the_8_connected_region() {
        let mut s = prepared_random_search();
        let (hw, hh) = s.size();
        let p = s.p.data_bytes().expect("P").to_vec();
        let (mut grown, mut overflowed) = (0, 0);
        for (sx, sy, level) in [
            (40, 30, 120u8),
            (10, 50, 140),
            (70, 5, 100),
            (35, 35, 160),
            (20, 20, 175),
            (60, 40, 185),
            (5, 5, 200),
        ] {
            // Reference: 8-connected breadth-first fill within +-40.
            let (wx0, wy0, wx1, wy1) = (
                (sx - 40).max(0),
                (sy - 40).max(0),
                (sx + 41).min(hw),
                (sy + 41).min(hh),
            );
            let mut seen = vec![false; (hw * hh) as usize];
            let mut todo = vec![(sx, sy)];
            seen[(sy * hw + sx) as usize] = true;
            let (mut n, mut mx) = (0usize, 0i64);
            while let Some((x, y)) = todo.pop() {
                n += 1;
                mx += i64::from(x);
                for ny in (y - 1).max(wy0)..=(y + 1).min(wy1 - 1) {
                    for nx in (x - 1).max(wx0)..=(x + 1).min(wx1 - 1) {
                        let i = (ny * hw + nx) as usize;
                        if !seen[i] && p[i] >= level {
                            seen[i] = true;
                            todo.push((nx, ny));
                        }
                    }
                }
            }
            match s.flood(sx, sy, level) {
                Some(f) => {
                    assert!(n as f64 <= MAX_REGION_PX);
                    assert_eq!(f.n as usize, n, "seed ({sx}, {sy}) level {level}");
                    assert!((f.cx - mx as f64 / n as f64).abs() < 1e-9);
                    grown += 1;
                }
                None => {
                    assert!(
                        n as f64 > MAX_REGION_PX,
                        "seed ({sx}, {sy}) level {level}: {n}"
                    );
                    assert!(s.flood(sx, sy, level).is_none());
                    assert!(s.overflowed.len() == 1, "the second call was skipped");
                    s.overflowed.clear();
                    overflowed += 1;
                }
            }
        }
        assert!(
            grown > 0 && overflowed > 0,
            "grown {grown}, overflowed {overflowed}"
        );
    }

    #[test]
    fn floods_across_the_stamp_wrap_find_the_same_regions() {
        let mut s = prepared_random_search();
        let seeds = [(10, 50, 140u8), (40, 30, 120), (35, 35, 160), (70, 5, 100)];
        let flood = |s: &mut SpotSearch, k: usize| {
            let (x, y, level) = seeds[k];
            s.flood(x, y, level).map(|f| (f.n, f.bbox))
        };
        // The first floods leave the marks 1..=4. Past the wrap the stamps
        // start again at 1, which the second flood takes, the first
        // seed's: its stale marks would hide its whole region.
        let fresh: Vec<_> = (0..seeds.len()).map(|k| flood(&mut s, k)).collect();
        assert!(fresh[0].is_some());
        s.stamp = u16::MAX - 1;
        for k in [1, 0, 2, 3] {
            assert_eq!(flood(&mut s, k), fresh[k], "seed {k}");
        }
        assert!(s.stamp < 8, "the stamp wrapped");
    }

    #[test]
    fn the_histogram_median_is_the_sorted_median() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for n in [1usize, 2, 7, 8, 255, 1000] {
            let pixels: Vec<[u8; 4]> = (0..n).map(|_| rng.random()).collect();
            let mut levels = Levels::default();
            for px in &pixels {
                levels.add(px[0], &px[1..]);
            }
            let sorted = |k: usize| {
                let mut v: Vec<u8> = pixels.iter().map(|px| px[k]).collect();
                *v.select_nth_unstable(n / 2).1
            };
            assert_eq!(levels.median(&levels.p), sorted(0), "n = {n}");
            for ch in 0..3 {
                assert_eq!(levels.median(&levels.colour[ch]), sorted(ch + 1), "n = {n}");
            }
        }
    }
}
