//! The shared front end of the intensity detectors: P = lambda*I + mu*R
//! thresholded on a coarse grid to find bright blobs fast, then each blob
//! analysed at full resolution inside a small window.
//!
//! Why a coarse grid: thresholding P over a whole 720x576 frame and running
//! morphology, contours and Sobel on it costs several milliseconds; the marker
//! is a few hundred pixels. One pass over the frame marks 4x4 blocks holding
//! any pixel with P >= threshold (no pixel is lost, only its position is
//! blurred), and the paper's pipeline then runs unchanged, at full
//! resolution, in a window around each marked blob.

use opencv::core::{CV_8UC1, Mat, Point, Rect, Scalar, Size, Vector};
use opencv::imgproc;
use opencv::prelude::*;

/// Side of a coarse block, pixels.
pub const BLOCK: i32 = 4;
/// At most this many blobs (the largest) are analysed per search; a frame
/// with more bright blobs is mostly glare and the rest are noise.
pub const MAX_BLOBS: usize = 48;

/// P = lambda*I + mu*R in fixed point (x1024), I = BT.601 grey.
///
/// The channel weights are at most 1024 (lambda + mu <= 1, checked by the
/// config) and kept as `u16`: a product of two 16-bit values is one the
/// compiler vectorises with SSE2's 16-bit multiplies, where a full 32-bit
/// multiply has no SSE2 instruction.
#[derive(Debug, Clone, Copy)]
pub struct Weights {
    b: u16,
    g: u16,
    r: u16,
    threshold: u32,
    /// The smallest channel value a pixel with P >= threshold can have as its
    /// maximum channel (P is a weighted mean, so P <= max channel): bytes
    /// all below this cannot hold a bright pixel, which the coarse pass tests
    /// on plain bytes, ignoring which channel each byte is.
    channel_floor: u8,
}

impl Weights {
    pub fn new(lambda: f64, mu: f64, threshold: f64) -> Self {
        let q = |w: f64| (w * 1024.0).round().max(0.0) as u32;
        let weight = |w: f64| q(w).min(u32::from(u16::MAX)) as u16;
        let (b, g, r) = (
            weight(lambda * 0.114),
            weight(lambda * 0.587),
            weight(lambda * 0.299 + mu),
        );
        let threshold = q(threshold);
        // P <= (b + g + r) * max channel, so P >= threshold needs
        // max channel >= ceil(threshold / (b + g + r)).
        let sum = (u32::from(b) + u32::from(g) + u32::from(r)).max(1);
        let floor = threshold.div_ceil(sum).min(255) as u8;
        Self {
            b,
            g,
            r,
            threshold,
            channel_floor: floor,
        }
    }

    #[inline]
    fn p(&self, px: &[u8]) -> u32 {
        u32::from(self.b) * u32::from(px[0])
            + u32::from(self.g) * u32::from(px[1])
            + u32::from(self.r) * u32::from(px[2])
    }

    #[inline]
    pub fn above(&self, px: &[u8]) -> bool {
        self.p(px) >= self.threshold
    }

    /// P of one BGR pixel, 0..255 (rounded down).
    #[inline]
    pub fn level(&self, px: &[u8]) -> u8 {
        (self.p(px) >> 10).min(255) as u8
    }

    /// P of every pixel of three channel planes into `out` (the same values
    /// as [`Self::level`]); a plain loop over planes, which the compiler
    /// vectorises, where interleaved BGR bytes would keep it scalar.
    ///
    /// In 16 bits (8 lanes per SSE2 multiply, 2x faster than 32 bits): with
    /// each weight w = 4 a + e (e < 4), P = floor((4 A + E) / 1024) for
    /// A = sum a x and E = sum e x equals floor((A + floor(E / 4)) / 256),
    /// and A + E / 4 <= 255 (sum of w) / 4 fits 16 bits while the weights
    /// sum to at most 1028 (the config keeps lambda + mu <= 1: 1024 after
    /// rounding, at most 1026); heavier weights take 32 bits.
    pub fn level_planes(&self, b: &[u8], g: &[u8], r: &[u8], out: &mut [u8]) {
        let pixels = out.iter_mut().zip(b).zip(g).zip(r);
        if self.weight_sum() > 1028 {
            for (((o, &b), &g), &r) in pixels {
                *o = self.level(&[b, g, r]);
            }
            return;
        }
        let (ab, ag, ar) = (self.b >> 2, self.g >> 2, self.r >> 2);
        let (eb, eg, er) = (self.b & 3, self.g & 3, self.r & 3);
        for (((o, &b), &g), &r) in pixels {
            let (b, g, r) = (u16::from(b), u16::from(g), u16::from(r));
            let a = ab * b + ag * g + ar * r;
            let e = eb * b + eg * g + er * r;
            *o = ((a + (e >> 2)) >> 8).min(255) as u8;
        }
    }

    /// b + g + r: 1024 when lambda + mu = 1 (up to rounding).
    fn weight_sum(&self) -> u32 {
        u32::from(self.b) + u32::from(self.g) + u32::from(self.r)
    }

    /// The same weights with the threshold of P set to `threshold` (0..255).
    pub fn with_threshold(&self, threshold: f64) -> Self {
        let sum = self.weight_sum().max(1);
        let threshold = (threshold * 1024.0).round().max(0.0) as u32;
        Self {
            threshold,
            channel_floor: threshold.div_ceil(sum).min(255) as u8,
            ..*self
        }
    }
}

/// BT.601 grey of one BGR pixel, 0..255.
#[inline]
pub fn grey(px: &[u8]) -> i32 {
    (117 * i32::from(px[0]) + 601 * i32::from(px[1]) + 306 * i32::from(px[2]) + 512) >> 10
}

/// A bright blob found on the coarse grid, as a full-resolution rectangle.
#[derive(Debug, Clone, Copy)]
pub struct Blob {
    pub rect: Rect,
    pub blocks: usize,
}

/// Reused buffers of the coarse search.
#[derive(Debug, Default)]
pub struct CoarseSearch {
    grid: Vec<u8>,
    stack: Vec<usize>,
}

impl CoarseSearch {
    /// Bright blobs of the continuous BGR frame `data` (`width` pixels per
    /// row) inside `roi`, largest first, at most [`MAX_BLOBS`].
    pub fn find(&mut self, data: &[u8], width: i32, roi: Rect, w: &Weights) -> Vec<Blob> {
        let gw = ((roi.width + BLOCK - 1) / BLOCK) as usize;
        let gh = ((roi.height + BLOCK - 1) / BLOCK) as usize;
        self.grid.clear();
        self.grid.resize(gw * gh, 0);
        let stride = width as usize * 3;
        for y in 0..roi.height as usize {
            let start = (roi.y as usize + y) * stride + roi.x as usize * 3;
            let row = &data[start..start + roi.width as usize * 3];
            // Most rows of a frame hold no byte bright enough for P to pass:
            // a byte-wise maximum (vectorised) rules them out at once.
            if row.iter().copied().max().unwrap_or(0) < w.channel_floor {
                continue;
            }
            let cells = &mut self.grid[(y / BLOCK as usize) * gw..][..gw];
            for (cell, chunk) in cells.iter_mut().zip(row.chunks(BLOCK as usize * 3)) {
                if chunk.iter().copied().max().unwrap_or(0) < w.channel_floor {
                    continue;
                }
                let mut any = false;
                for px in chunk.chunks_exact(3) {
                    any |= w.above(px);
                }
                *cell |= u8::from(any);
            }
        }
        let mut blobs = Vec::new();
        for seed in 0..self.grid.len() {
            if self.grid[seed] != 1 {
                continue;
            }
            self.grid[seed] = 2;
            self.stack.push(seed);
            let (mut x0, mut y0, mut x1, mut y1, mut n) = (usize::MAX, usize::MAX, 0, 0, 0);
            while let Some(i) = self.stack.pop() {
                let (x, y) = (i % gw, i / gw);
                (x0, y0, x1, y1, n) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y), n + 1);
                for ny in y.saturating_sub(1)..=(y + 1).min(gh - 1) {
                    for nx in x.saturating_sub(1)..=(x + 1).min(gw - 1) {
                        let j = ny * gw + nx;
                        if self.grid[j] == 1 {
                            self.grid[j] = 2;
                            self.stack.push(j);
                        }
                    }
                }
            }
            let rx = roi.x + x0 as i32 * BLOCK;
            let ry = roi.y + y0 as i32 * BLOCK;
            let rx1 = (roi.x + (x1 as i32 + 1) * BLOCK).min(roi.x + roi.width);
            let ry1 = (roi.y + (y1 as i32 + 1) * BLOCK).min(roi.y + roi.height);
            blobs.push(Blob {
                rect: Rect::new(rx, ry, rx1 - rx, ry1 - ry),
                blocks: n,
            });
        }
        blobs.sort_by_key(|b| std::cmp::Reverse(b.blocks));
        blobs.truncate(MAX_BLOBS);
        blobs
    }
}

/// `rect` grown by `pad` on every side and clipped to a `width` x `height` image.
pub fn grow(rect: Rect, pad: i32, width: i32, height: i32) -> Rect {
    let x0 = (rect.x - pad).max(0);
    let y0 = (rect.y - pad).max(0);
    let x1 = (rect.x + rect.width + pad).min(width);
    let y1 = (rect.y + rect.height + pad).min(height);
    Rect::new(x0, y0, (x1 - x0).max(0), (y1 - y0).max(0))
}

/// One contour of the cleaned binary P image inside a window.
#[derive(Debug, Clone)]
pub struct Region {
    /// Full-frame bounding rectangle.
    pub rect: Rect,
    /// Full-frame contour points.
    pub contour: Vec<Point>,
    /// Pixels of the mask inside the rectangle and their centroid (Eqs. 1-2).
    pub area: f64,
    pub u: f64,
    pub v: f64,
}

/// The binary P image of a window after opening then closing (the paper's
/// "morphological operations"), with its contours.
pub struct WindowMask {
    pub window: Rect,
    pub mask: Mat,
    pub regions: Vec<Region>,
}

/// Thresholds P in `window` of the frame, cleans it with `kernel` and
/// returns its outer contours with at least `min_area` pixels.
pub fn window_regions(
    data: &[u8],
    width: i32,
    window: Rect,
    w: &Weights,
    kernel: &Mat,
    min_area: f64,
) -> opencv::Result<WindowMask> {
    let mut raw =
        Mat::new_rows_cols_with_default(window.height, window.width, CV_8UC1, Scalar::all(0.0))?;
    {
        let out = raw.data_bytes_mut()?;
        let stride = width as usize * 3;
        for y in 0..window.height as usize {
            let start = (window.y as usize + y) * stride + window.x as usize * 3;
            let row = &data[start..start + window.width as usize * 3];
            let dst = &mut out[y * window.width as usize..][..window.width as usize];
            for (d, px) in dst.iter_mut().zip(row.chunks_exact(3)) {
                *d = if w.above(px) { 255 } else { 0 };
            }
        }
    }
    let mut opened = Mat::default();
    let border = imgproc::morphology_default_border_value()?;
    let anchor = Point::new(-1, -1);
    imgproc::morphology_ex(
        &raw,
        &mut opened,
        imgproc::MORPH_OPEN,
        kernel,
        anchor,
        1,
        opencv::core::BORDER_CONSTANT,
        border,
    )?;
    let mut mask = Mat::default();
    imgproc::morphology_ex(
        &opened,
        &mut mask,
        imgproc::MORPH_CLOSE,
        kernel,
        anchor,
        1,
        opencv::core::BORDER_CONSTANT,
        border,
    )?;
    let mut contours = Vector::<Vector<Point>>::new();
    imgproc::find_contours(
        &mask,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_NONE,
        Point::new(0, 0),
    )?;
    let bytes = mask.data_bytes()?;
    let mut regions = Vec::new();
    for c in contours.iter() {
        let r = imgproc::bounding_rect(&c)?;
        let (mut m00, mut m10, mut m01) = (0.0, 0.0, 0.0);
        for y in r.y..r.y + r.height {
            let row = &bytes[(y * window.width) as usize..][..window.width as usize];
            for x in r.x..r.x + r.width {
                if row[x as usize] != 0 {
                    m00 += 1.0;
                    m10 += f64::from(x);
                    m01 += f64::from(y);
                }
            }
        }
        if m00 < min_area.max(1.0) {
            continue;
        }
        let off = Point::new(window.x, window.y);
        regions.push(Region {
            rect: Rect::new(r.x + window.x, r.y + window.y, r.width, r.height),
            contour: c.iter().map(|p| p + off).collect(),
            area: m00,
            u: m10 / m00 + f64::from(window.x),
            v: m01 / m00 + f64::from(window.y),
        });
    }
    Ok(WindowMask {
        window,
        mask,
        regions,
    })
}

/// The square structuring element of side `k` (odd).
pub fn kernel(k: u32) -> opencv::Result<Mat> {
    let k = k.max(1) as i32;
    imgproc::get_structuring_element(imgproc::MORPH_RECT, Size::new(k, k), Point::new(-1, -1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every byte value in every channel, the corners of the cube and
    /// 20,000 seeded random pixels.
    fn planes() -> [Vec<u8>; 3] {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
        let mut planes: [Vec<u8>; 3] = Default::default();
        for _ in 0..20_000 {
            for plane in planes.iter_mut() {
                plane.push(rng.random());
            }
        }
        for v in 0..=255u8 {
            for (k, plane) in planes.iter_mut().enumerate() {
                plane.push(v);
                plane.push(v.wrapping_mul(37).wrapping_add(k as u8 * 91));
                plane.push(255 - v / (k as u8 + 1));
            }
        }
        for corner in 0..8u8 {
            for (k, plane) in planes.iter_mut().enumerate() {
                plane.push(if corner >> k & 1 == 1 { 255 } else { 0 });
            }
        }
        planes
    }

    #[test]
    fn p_of_planes_is_p_of_each_pixel_for_any_weights() {
        let [b, g, r] = planes();
        // lambda + mu up to 1 (the config's range) take the 16-bit path;
        // 1.5 (outside it) the 32-bit one.
        for (lambda, mu) in [
            (0.6, 0.4),
            (1.0, 0.0),
            (0.0, 1.0),
            (0.5, 0.5),
            (0.33, 0.67),
            (0.9, 0.6),
        ] {
            let w = Weights::new(lambda, mu, 200.0);
            let mut out = vec![0u8; b.len()];
            w.level_planes(&b, &g, &r, &mut out);
            for (i, &p) in out.iter().enumerate() {
                assert_eq!(
                    p,
                    w.level(&[b[i], g[i], r[i]]),
                    "lambda {lambda} mu {mu} pixel {i}"
                );
            }
        }
    }
}
