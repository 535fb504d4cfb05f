//! SLIC superpixels (our own implementation, [`Slic`]; OpenCV's ximgproc one
//! was a third of MR's and BD's time) of a shrunk frame, and the region
//! adjacency graph both saliency methods are built on.

use anyhow::{Result, ensure};
use opencv::core::{CV_8UC3, Mat, Point, Size};
use opencv::imgproc;
use opencv::prelude::*;

/// SLIC iterations: 5 are enough on a small frame (OpenCV's default is 10).
const ITERATIONS: i32 = 5;
/// Side of the top-hat kernel on the shrunk frame, pixels: larger than a
/// marker with its halo, smaller than the tissue's shading and vignette.
const TOPHAT_PX: i32 = 11;
/// Smallest SLIC region size used, pixels.
const MIN_REGION: u32 = 3;
/// Compactness of SLIC (OpenCV's default); lower follows colour edges more.
const RULER: f32 = 10.0;
/// Connected fragments smaller than this percentage of a superpixel's area
/// are merged into a neighbour (OpenCV's `enforce_label_connectivity(25)`).
const MIN_FRAGMENT_PCT: usize = 25;

/// Most superpixels a frame is cut into (at the default 10-pixel regions, a
/// shrunk frame of 409 600 pixels, e.g. a 1280 x 720 frame halved). BD keeps
/// the geodesic distance of every pair (n^2 bytes) and both methods take
/// O(n^2) time per frame, so larger frames are shrunk further to stay under
/// this: memory and time then no longer grow with the frame. (SLIC's
/// fragment merging keeps every superpixel at least a quarter region, so
/// the count cannot exceed 4 x this + 1 even in the worst case.)
pub const MAX_SUPERPIXELS: usize = 4096;
/// Most pixels of the shrunk frame that is segmented (SLIC keeps ~40 bytes
/// per pixel): with large regions this, not [`MAX_SUPERPIXELS`], bounds the
/// shrink.
pub const MAX_SEGMENT_PIXELS: usize = 1 << 20;

/// Superpixels of a `width` x `height` image and their statistics.
#[derive(Debug, Clone)]
pub struct Superpixels {
    pub width: usize,
    pub height: usize,
    /// Superpixel index of every pixel, row-major.
    pub labels: Vec<usize>,
    /// Mean CIE Lab colour (L 0..100, a and b about -128..127).
    pub lab: Vec<[f64; 3]>,
    /// Mean position, x / width and y / height (0..1).
    pub xy: Vec<[f64; 2]>,
    /// Pixels per superpixel.
    pub count: Vec<usize>,
    /// Sorted neighbours sharing an edge (4-connectivity).
    pub neighbours: Vec<Vec<usize>>,
    /// Superpixels touching the top, bottom, left and right image sides.
    pub sides: [Vec<usize>; 4],
}

impl Superpixels {
    pub fn len(&self) -> usize {
        self.lab.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lab.is_empty()
    }

    /// Superpixels on any image side, without repeats.
    pub fn boundary(&self) -> Vec<usize> {
        let mut b: Vec<usize> = self.sides.iter().flatten().copied().collect();
        b.sort_unstable();
        b.dedup();
        b
    }

    /// Euclidean Lab distance between superpixels `i` and `j`.
    pub fn colour_distance(&self, i: usize, j: usize) -> f64 {
        let (a, b) = (self.lab[i], self.lab[j]);
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }
}

/// How a frame is shrunk before segmentation: the factor actually used, the
/// shrunk size and the region size on the shrunk frame, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShrinkPlan {
    pub factor: u32,
    pub width: i32,
    pub height: i32,
    pub region: u32,
}

/// The shrink for a `cols` x `rows` frame: the configured `downsample`, or
/// the smallest larger factor at which the shrunk frame holds at most
/// [`MAX_SUPERPIXELS`] regions and [`MAX_SEGMENT_PIXELS`] pixels. The region
/// is `region_size`, or a third of the shrunk frame's short side if that is
/// smaller. `None` when no factor leaves room for regions of at least
/// `MIN_REGION` pixels (a frame too small, or too thin, for superpixels).
pub fn shrink_plan(cols: i32, rows: i32, downsample: u32, region_size: u32) -> Option<ShrinkPlan> {
    let mut f = i64::from(downsample.max(1));
    let (cols, rows) = (i64::from(cols), i64::from(rows));
    loop {
        let (w, h) = ((cols / f).max(1), (rows / f).max(1));
        let region = i64::from(region_size).min(w.min(h) / 3);
        if region < i64::from(MIN_REGION) {
            return None;
        }
        let regions = w * h / (region * region);
        if regions <= MAX_SUPERPIXELS as i64 && w * h <= MAX_SEGMENT_PIXELS as i64 {
            return Some(ShrinkPlan {
                factor: u32::try_from(f).ok()?,
                width: i32::try_from(w).ok()?,
                height: i32::try_from(h).ok()?,
                region: u32::try_from(region).ok()?,
            });
        }
        f += 1;
    }
}

/// Shrinks a continuous BGR frame as [`shrink_plan`] says (area averaging),
/// enhances its contrast and segments it into superpixels of about the
/// plan's region size per side.
///
/// The contrast enhancement (the paper's unnamed "image preprocessing") is a
/// white top-hat per channel: it removes the vignette and the slow tissue
/// shading, which otherwise make the bright middle of every endoscope frame
/// the most salient object, and keeps small bright structures.
///
/// `Ok(None)` when the frame is too small for superpixels (OpenCV's SLIC
/// crashed on images smaller than about two regions; ours keeps the rule).
pub fn segment(
    bgr: &Mat,
    downsample: u32,
    region_size: u32,
) -> Result<Option<(ShrinkPlan, Superpixels)>> {
    let Some(plan) = shrink_plan(bgr.cols(), bgr.rows(), downsample, region_size) else {
        return Ok(None);
    };
    let size = Size::new(plan.width, plan.height);
    let region_size = plan.region as i32;
    let mut small = Mat::default();
    imgproc::resize(bgr, &mut small, size, 0.0, 0.0, imgproc::INTER_AREA)?;
    ensure!(
        small.typ() == CV_8UC3,
        "internal: expected an 8-bit BGR frame"
    );
    let kernel = imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(TOPHAT_PX, TOPHAT_PX),
        Point::new(-1, -1),
    )?;
    let mut enhanced = Mat::default();
    imgproc::morphology_ex(
        &small,
        &mut enhanced,
        imgproc::MORPH_TOPHAT,
        &kernel,
        Point::new(-1, -1),
        1,
        opencv::core::BORDER_REPLICATE,
        imgproc::morphology_default_border_value()?,
    )?;
    let mut lab = Mat::default();
    imgproc::cvt_color(&enhanced, &mut lab, imgproc::COLOR_BGR2Lab, 0)?;
    let (w, h) = (size.width as usize, size.height as usize);
    let pixels = lab.data_bytes()?;
    let mut slic = Slic::default();
    let (raw, n) = slic.run(pixels, w, h, region_size as usize);
    let n = n.max(1);
    let labels: Vec<usize> = raw.iter().map(|&l| (l as usize).min(n - 1)).collect();
    let mut sum = vec![[0.0f64; 5]; n];
    let mut count = vec![0usize; n];
    for (i, (&l, px)) in labels.iter().zip(pixels.chunks_exact(3)).enumerate() {
        let s = &mut sum[l];
        s[0] += f64::from(px[0]) * 100.0 / 255.0;
        s[1] += f64::from(px[1]) - 128.0;
        s[2] += f64::from(px[2]) - 128.0;
        let (x, y) = (i % w, i / w);
        s[3] += x as f64 / w as f64;
        s[4] += y as f64 / h as f64;
        count[l] += 1;
    }
    let mut neighbours = vec![Vec::new(); n];
    let mut link = |a: usize, b: usize| {
        if a != b {
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
    };
    for y in 0..h {
        for x in 0..w {
            let l = labels[y * w + x];
            if x + 1 < w {
                link(l, labels[y * w + x + 1]);
            }
            if y + 1 < h {
                link(l, labels[(y + 1) * w + x]);
            }
        }
    }
    for nb in &mut neighbours {
        nb.sort_unstable();
        nb.dedup();
    }
    let side = |it: &mut dyn Iterator<Item = usize>| {
        let mut v: Vec<usize> = it.map(|i| labels[i]).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let sides = [
        side(&mut (0..w)),
        side(&mut ((h - 1) * w..h * w)),
        side(&mut (0..h).map(|y| y * w)),
        side(&mut (0..h).map(|y| y * w + w - 1)),
    ];
    let (lab_mean, xy) = sum
        .iter()
        .zip(&count)
        .map(|(s, &c)| {
            let c = c.max(1) as f64;
            ([s[0] / c, s[1] / c, s[2] / c], [s[3] / c, s[4] / c])
        })
        .unzip();
    Ok(Some((
        plan,
        Superpixels {
            width: w,
            height: h,
            labels,
            lab: lab_mean,
            xy,
            count,
            neighbours,
            sides,
        },
    )))
}

/// SLIC (Achanta et al., TPAMI 2012) on an 8-bit Lab image, in place of
/// OpenCV's `ximgproc::SuperpixelSLIC`: the same algorithm (seeds on a grid
/// of step `step`, `ITERATIONS` rounds of assigning each pixel to the
/// nearest centre within 2 steps by colour + (RULER / step)^2 x squared
/// image distance, then moving each centre to its pixels' mean, then
/// merging fragments below a quarter of a superpixel into a neighbour).
/// Why our own: OpenCV's took about 25 ms on the 360 x 288 frame (it works in
/// per-channel float planes with a general distance); this one keeps the
/// per-pixel distance in a tight row loop and takes a few ms.
#[derive(Debug, Default)]
pub struct Slic {
    /// The image as f32 planes (L, a, b) and the x coordinate of each column:
    /// the assignment loop then runs on contiguous floats, vectorised.
    planes: [Vec<f32>; 3],
    xs: Vec<f32>,
    dist: Vec<f32>,
    label: Vec<u32>,
    out: Vec<u32>,
    stack: Vec<usize>,
}

impl Slic {
    /// Labels (0..count) of every pixel of the `w` x `h` Lab image `lab`
    /// (3 bytes per pixel, rows contiguous), and the count.
    pub fn run(&mut self, lab: &[u8], w: usize, h: usize, step: usize) -> (&[u32], usize) {
        let step = step.max(1);
        let nx = ((w as f64 / step as f64).round() as usize).max(1);
        let ny = ((h as f64 / step as f64).round() as usize).max(1);
        // Centres: L, a, b, x, y.
        let mut centres: Vec<[f32; 5]> = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let x = ((i as f64 + 0.5) * w as f64 / nx as f64) as usize;
                let y = ((j as f64 + 0.5) * h as f64 / ny as f64) as usize;
                let (x, y) = (x.min(w - 1), y.min(h - 1));
                let p = &lab[(y * w + x) * 3..][..3];
                centres.push([
                    f32::from(p[0]),
                    f32::from(p[1]),
                    f32::from(p[2]),
                    x as f32,
                    y as f32,
                ]);
            }
        }
        let invwt = (RULER / step as f32).powi(2);
        let reach = step as f32;
        for (c, plane) in self.planes.iter_mut().enumerate() {
            plane.clear();
            plane.extend(lab.chunks_exact(3).map(|p| f32::from(p[c])));
        }
        self.xs.clear();
        self.xs.extend((0..w).map(|x| x as f32));
        self.dist.clear();
        self.dist.resize(w * h, f32::INFINITY);
        self.label.clear();
        self.label.resize(w * h, 0);
        let mut sums = vec![[0.0f64; 6]; centres.len()];
        for _ in 0..ITERATIONS {
            self.dist.fill(f32::INFINITY);
            for (k, c) in centres.iter().enumerate() {
                let k = k as u32;
                let x0 = (c[3] - reach).max(0.0) as usize;
                let x1 = ((c[3] + reach) as usize + 1).min(w);
                let y0 = (c[4] - reach).max(0.0) as usize;
                let y1 = ((c[4] + reach) as usize + 1).min(h);
                for y in y0..y1 {
                    let dy = y as f32 - c[4];
                    let dy2 = dy * dy * invwt;
                    let (a, b) = (y * w + x0, y * w + x1);
                    let pixels = self.planes[0][a..b]
                        .iter()
                        .zip(&self.planes[1][a..b])
                        .zip(&self.planes[2][a..b])
                        .zip(&self.xs[x0..x1]);
                    let out = self.dist[a..b].iter_mut().zip(&mut self.label[a..b]);
                    // Branch-free so that it vectorises: the comparison is
                    // close to a coin toss near superpixel borders.
                    for ((((l, ca), cb), x), (d, lab)) in pixels.zip(out) {
                        let (dl, da, db, dx) = (l - c[0], ca - c[1], cb - c[2], x - c[3]);
                        let v = dl * dl + da * da + db * db + dx * dx * invwt + dy2;
                        let better = v < *d;
                        *d = if better { v } else { *d };
                        *lab = if better { k } else { *lab };
                    }
                }
            }
            for s in sums.iter_mut() {
                *s = [0.0; 6];
            }
            // Row by row: a division per pixel for x and y cost as much as
            // the assignment itself.
            for (y, (labels, px)) in self
                .label
                .chunks_exact(w)
                .zip(lab.chunks_exact(w * 3))
                .enumerate()
            {
                for (x, (&l, p)) in labels.iter().zip(px.chunks_exact(3)).enumerate() {
                    let s = &mut sums[l as usize];
                    s[0] += f64::from(p[0]);
                    s[1] += f64::from(p[1]);
                    s[2] += f64::from(p[2]);
                    s[3] += x as f64;
                    s[4] += y as f64;
                    s[5] += 1.0;
                }
            }
            for (c, s) in centres.iter_mut().zip(&sums) {
                if s[5] > 0.0 {
                    for k in 0..5 {
                        c[k] = (s[k] / s[5]) as f32;
                    }
                }
            }
        }
        let count = self.connect(w, h, (step * step * MIN_FRAGMENT_PCT / 100).max(1));
        (&self.out, count)
    }

    /// Relabels 4-connected pieces of equal label 0.. in scan order; a piece
    /// smaller than `min_size` joins the piece of its first pixel's left or
    /// upper neighbour (as Achanta et al.'s connectivity step). Returns the
    /// number of labels.
    fn connect(&mut self, w: usize, h: usize, min_size: usize) -> usize {
        const NONE: u32 = u32::MAX;
        self.out.clear();
        self.out.resize(w * h, NONE);
        let mut next = 0u32;
        let mut piece = Vec::new();
        for start in 0..w * h {
            if self.out[start] != NONE {
                continue;
            }
            let (sx, sy) = (start % w, start / w);
            // An already labelled neighbour to merge a small piece into.
            let mut adjacent = if next > 0 { next - 1 } else { 0 };
            if sx > 0 && self.out[start - 1] != NONE {
                adjacent = self.out[start - 1];
            } else if sy > 0 && self.out[start - w] != NONE {
                adjacent = self.out[start - w];
            }
            let old = self.label[start];
            piece.clear();
            self.out[start] = next;
            self.stack.push(start);
            while let Some(i) = self.stack.pop() {
                piece.push(i);
                let (x, y) = (i % w, i / w);
                let visit = |j: usize, out: &mut Vec<u32>, stack: &mut Vec<usize>| {
                    if out[j] == NONE && self.label[j] == old {
                        out[j] = next;
                        stack.push(j);
                    }
                };
                if x > 0 {
                    visit(i - 1, &mut self.out, &mut self.stack);
                }
                if x + 1 < w {
                    visit(i + 1, &mut self.out, &mut self.stack);
                }
                if y > 0 {
                    visit(i - w, &mut self.out, &mut self.stack);
                }
                if y + 1 < h {
                    visit(i + w, &mut self.out, &mut self.stack);
                }
            }
            if piece.len() < min_size && next > 0 {
                for &i in &piece {
                    self.out[i] = adjacent;
                }
            } else {
                next += 1;
            }
        }
        next as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shrink_plan_keeps_usual_frames_and_bounds_huge_ones() {
        let usual = ShrinkPlan {
            factor: 2,
            width: 360,
            height: 288,
            region: 10,
        };
        assert_eq!(shrink_plan(720, 576, 2, 10), Some(usual));
        for (w, h, region) in [(8000, 8000, 10), (40_000, 40_000, 4), (20_000, 300, 64)] {
            let p = shrink_plan(w, h, 2, region).expect("plan");
            let pixels = p.width as usize * p.height as usize;
            assert!(pixels <= MAX_SEGMENT_PIXELS, "{p:?}");
            assert!(
                pixels / (p.region * p.region) as usize <= MAX_SUPERPIXELS,
                "{p:?}"
            );
        }
        // Too thin for regions of MIN_REGION at any factor.
        assert_eq!(shrink_plan(1_000_000, 20, 2, 10), None);
    }
}
