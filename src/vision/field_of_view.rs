//! The endoscope's circular field of view (`detector.field_of_view_px`).
//!
//! An endoscope's optics show a disc; outside it the frame is black. To
//! the intensity+gradient search that black is tissue of level 0: it pulls
//! down the background of C near the rim (so texture there stands out)
//! and darkens the tissue rings of every candidate that reaches it. On the
//! real-photograph corpus with its corners blacked out
//! (`build_real_corpus.py --fov 0.78`) the search lost 3-4 % of the spots
//! inside the view, some far from the rim (docs/vision.md).
//! With the disc configured, the half image's pixels outside it take the
//! mean colour of the pixels inside (of the searched window), so the rim
//! adds no contrast of its own: the detector then behaves as on frames
//! without black corners, the spots won back and, where no spot is, the
//! false positives that the rim's candidates had hidden by making it
//! abstain.

/// A disc in full-frame pixels: centre and radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldOfView {
    pub cx: f64,
    pub cy: f64,
    pub radius: f64,
}

impl FieldOfView {
    /// From the config's `[cx, cy, r]` (checked by the config's
    /// validation); anything else, e.g. the empty default, is the whole
    /// frame.
    pub fn from_config(values: &[f64]) -> Option<Self> {
        match *values {
            [cx, cy, radius] => Some(Self { cx, cy, radius }),
            _ => None,
        }
    }

    /// The columns `lo..hi` of half-image row `y` whose centres lie inside
    /// the disc, for a half image of width `hw` whose pixel (0, 0) covers
    /// the frame's pixels from `origin` (2 x 2 frame pixels per pixel).
    fn inside_columns(&self, y: i32, hw: i32, origin: (i32, i32)) -> (usize, usize) {
        let dy = f64::from(origin.1) + 2.0 * f64::from(y) + 0.5 - self.cy;
        let half_chord = self.radius * self.radius - dy * dy;
        if half_chord < 0.0 {
            return (0, 0);
        }
        let w = half_chord.sqrt();
        // Half pixel x has its centre at origin.0 + 2 x + 0.5.
        let column = |frame_x: f64| (frame_x - f64::from(origin.0) - 0.5) / 2.0;
        let lo = column(self.cx - w).ceil().clamp(0.0, f64::from(hw));
        let hi = (column(self.cx + w).floor() + 1.0).clamp(lo, f64::from(hw));
        (lo as usize, hi as usize)
    }

    /// Gives the pixels of the half image `bgr` (BGR, `hw` x `hh`, its
    /// pixel (0, 0) covering the frame's pixels from `origin`) that lie
    /// outside the disc the mean colour of those inside. A window wholly
    /// inside is left alone; one wholly outside too (nothing to take a
    /// colour from).
    pub fn fill_outside(&self, bgr: &mut [u8], (hw, hh): (i32, i32), origin: (i32, i32)) {
        let rows: Vec<(usize, usize)> = (0..hh)
            .map(|y| self.inside_columns(y, hw, origin))
            .collect();
        let width = hw as usize;
        if rows.iter().all(|&(lo, hi)| lo == 0 && hi == width) {
            return;
        }
        let (mut sum, mut n) = ([0u64; 3], 0u64);
        for (row, &(lo, hi)) in bgr.chunks_exact(3 * width).zip(&rows) {
            // A row's sums fit 32 bits (16 million pixels of 255), which
            // keeps the loop in registers.
            let (mut b, mut g, mut r) = (0u32, 0u32, 0u32);
            for px in row[3 * lo..3 * hi].chunks_exact(3) {
                b += u32::from(px[0]);
                g += u32::from(px[1]);
                r += u32::from(px[2]);
            }
            sum[0] += u64::from(b);
            sum[1] += u64::from(g);
            sum[2] += u64::from(r);
            n += (hi - lo) as u64;
        }
        if n == 0 {
            return;
        }
        let mean = sum.map(|s| ((s + n / 2) / n) as u8);
        for (row, &(lo, hi)) in bgr.chunks_exact_mut(3 * width).zip(&rows) {
            let (left, rest) = row.split_at_mut(3 * lo);
            for px in left
                .chunks_exact_mut(3)
                .chain(rest[3 * (hi - lo)..].chunks_exact_mut(3))
            {
                px.copy_from_slice(&mean);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_config_gives_a_disc_or_the_whole_frame() {
        assert_eq!(FieldOfView::from_config(&[]), None);
        assert_eq!(
            FieldOfView::from_config(&[360.0, 288.0, 300.0]),
            Some(FieldOfView {
                cx: 360.0,
                cy: 288.0,
                radius: 300.0
            })
        );
    }

    /// Outside the disc every half pixel has the inside's mean colour;
    /// inside, nothing changes; the disc is judged at the half pixel's
    /// centre in frame coordinates (here a window at an offset).
    #[test]
    fn outside_the_disc_takes_the_mean_colour_of_the_inside() {
        let (hw, hh, origin) = (40, 30, (10, 20));
        let fov = FieldOfView {
            cx: 50.0,
            cy: 50.0,
            radius: 25.0,
        };
        let mut bgr: Vec<u8> = (0..hw * hh * 3).map(|i| (i * 7 % 251) as u8).collect();
        let before = bgr.clone();
        let centre = |x: i32, y: i32| {
            (
                f64::from(origin.0 + 2 * x) + 0.5,
                f64::from(origin.1 + 2 * y) + 0.5,
            )
        };
        let inside = |x: i32, y: i32| {
            let (u, v) = centre(x, y);
            (u - fov.cx).hypot(v - fov.cy) <= fov.radius
        };
        let (mut sum, mut n) = ([0u64; 3], 0u64);
        for y in 0..hh {
            for x in 0..hw {
                if inside(x, y) {
                    let i = ((y * hw + x) * 3) as usize;
                    for c in 0..3 {
                        sum[c] += u64::from(before[i + c]);
                    }
                    n += 1;
                }
            }
        }
        assert!(n > 100 && n < (hw * hh) as u64, "{n} pixels inside");
        let mean = sum.map(|s| ((s + n / 2) / n) as u8);
        fov.fill_outside(&mut bgr, (hw, hh), origin);
        for y in 0..hh {
            for x in 0..hw {
                let i = ((y * hw + x) * 3) as usize;
                let want = if inside(x, y) {
                    &before[i..i + 3]
                } else {
                    &mean[..]
                };
                assert_eq!(&bgr[i..i + 3], want, "half pixel ({x}, {y})");
            }
        }
    }

    #[test]
    fn a_window_wholly_inside_or_outside_is_left_alone() {
        let fov = FieldOfView {
            cx: 0.0,
            cy: 0.0,
            radius: 1000.0,
        };
        let mut bgr: Vec<u8> = (0..20 * 10 * 3).map(|i| i as u8).collect();
        let before = bgr.clone();
        fov.fill_outside(&mut bgr, (20, 10), (100, 100));
        assert_eq!(bgr, before);
        let far = FieldOfView { cx: 5000.0, ..fov };
        far.fill_outside(&mut bgr, (20, 10), (100, 100));
        assert_eq!(bgr, before);
    }
}
