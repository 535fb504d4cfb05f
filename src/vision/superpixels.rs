//! SLIC superpixels (OpenCV ximgproc) of a shrunk frame, and the region
//! adjacency graph both saliency methods are built on.

use anyhow::{Result, ensure};
use opencv::core::{CV_8UC3, Mat, Point, Size};
use opencv::imgproc;
use opencv::prelude::*;
use opencv::ximgproc;

/// SLIC iterations: 5 are enough on a small frame (OpenCV's default is 10).
const ITERATIONS: i32 = 5;
/// Side of the top-hat kernel on the shrunk frame, pixels: larger than a
/// marker with its halo, smaller than the tissue's shading and vignette.
const TOPHAT_PX: i32 = 11;
/// Smallest SLIC region size used, pixels.
const MIN_REGION: i32 = 3;
/// Compactness of SLIC (OpenCV's default); lower follows colour edges more.
const RULER: f32 = 10.0;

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

/// Shrinks a continuous BGR frame by `factor` (area averaging), enhances its
/// contrast and segments it into superpixels of about `region_size` pixels
/// per side.
///
/// The contrast enhancement (the paper's unnamed "image preprocessing") is a
/// white top-hat per channel: it removes the vignette and the slow tissue
/// shading, which otherwise make the bright middle of every endoscope frame
/// the most salient object, and keeps small bright structures.
///
/// `Ok(None)` when the shrunk frame is too small for superpixels (OpenCV's
/// SLIC crashes on images smaller than about two regions).
pub fn segment(bgr: &Mat, factor: u32, region_size: u32) -> Result<Option<(Mat, Superpixels)>> {
    let f = factor.max(1) as i32;
    let size = Size::new((bgr.cols() / f).max(1), (bgr.rows() / f).max(1));
    let region_size = (region_size as i32).min(size.width.min(size.height) / 3);
    if region_size < MIN_REGION {
        return Ok(None);
    }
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
    let mut slic = ximgproc::create_superpixel_slic(&lab, ximgproc::SLIC, region_size, RULER)?;
    slic.iterate(ITERATIONS)?;
    slic.enforce_label_connectivity(25)?;
    let n = slic.get_number_of_superpixels()?.max(1) as usize;
    let mut label_mat = Mat::default();
    slic.get_labels(&mut label_mat)?;
    let (w, h) = (size.width as usize, size.height as usize);
    let raw: &[i32] = label_mat.data_typed()?;
    let labels: Vec<usize> = raw
        .iter()
        .map(|&l| (l.max(0) as usize).min(n - 1))
        .collect();
    let pixels = lab.data_bytes()?;
    let mut sum = vec![[0.0f64; 5]; n];
    let mut count = vec![0usize; n];
    for (i, &l) in labels.iter().enumerate() {
        let px = &pixels[i * 3..i * 3 + 3];
        let s = &mut sum[l];
        s[0] += f64::from(px[0]) * 100.0 / 255.0;
        s[1] += f64::from(px[1]) - 128.0;
        s[2] += f64::from(px[2]) - 128.0;
        s[3] += (i % w) as f64 / w as f64;
        s[4] += (i / w) as f64 / h as f64;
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
        small,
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
