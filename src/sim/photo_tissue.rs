//! A photograph as the synthetic endoscope's tissue (`camera.tissue_photo`).
//!
//! The procedural tissue is ours: its red channel stops at 230 so that the
//! laser stays the reddest thing in view, and the detector was tuned on its
//! look. A photograph brings colour statistics, texture, glare and JPEG
//! history that nobody on the team shaped, so the closed loop (console,
//! `ctrvs sim` without `--geometry-only`, `ctrvs render`) can be tried on
//! backgrounds like the real-photograph corpus's.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

use opencv::core::{Mat, Rect, Size};
use opencv::imgproc;
use opencv::prelude::*;

use crate::image_file::read_colour_image;
use crate::locks::lock;

/// What identifies a texture already made: the file (as named, its size
/// and modification time, so an edited photo is read again) and `half`.
type TextureKey = (PathBuf, u64, Option<SystemTime>, usize);

/// The last texture made. A study renders every run's frames on the same
/// photograph; decoding it once per run cost more than the runs (a
/// 5120 x 2880 JPEG: 16.6 s instead of 8.2 s for 80 runs).
static LAST_TEXTURE: Mutex<Option<(TextureKey, Arc<[u8]>)>> = Mutex::new(None);

/// A seamless square BGR texture of side `2 * half` from the photograph at
/// `path` (the last one made is shared, not made again): its centred
/// square scaled to `half` pixels and mirrored into the four quadrants. The renderer wraps its tissue around the view; a photo
/// tiled as it is would show its borders as straight edges across the
/// tissue, which a gradient detector would see and no tissue has. Mirrored,
/// the texture is continuous everywhere (symmetric about the mirror lines).
pub fn photo_tissue(path: &Path, half: usize) -> Result<Arc<[u8]>, String> {
    let shown = path.display();
    let meta = std::fs::metadata(path).ok();
    let key = (
        path.to_path_buf(),
        meta.as_ref().map_or(0, |m| m.len()),
        meta.and_then(|m| m.modified().ok()),
        half,
    );
    if let Some((last, texture)) = lock(&LAST_TEXTURE).as_ref()
        && *last == key
    {
        return Ok(Arc::clone(texture));
    }
    let bgr = read_colour_image(path).map_err(|e| format!("{shown}: {e}"))?;
    let square = centred_square(&bgr, half).map_err(|e| format!("{shown}: {}", e.message))?;
    let bytes = square
        .data_bytes()
        .map_err(|e| format!("{shown}: {}", e.message))?;
    let texture: Arc<[u8]> = Arc::from(mirror_tile(bytes, half));
    *lock(&LAST_TEXTURE) = Some((key, Arc::clone(&texture)));
    Ok(texture)
}

/// The largest centred square of `bgr`, resized to `side` x `side`.
fn centred_square(bgr: &Mat, side: usize) -> opencv::Result<Mat> {
    let (w, h) = (bgr.cols(), bgr.rows());
    let s = w.min(h);
    let crop = Mat::roi(bgr, Rect::new((w - s) / 2, (h - s) / 2, s, s))?;
    let mut out = Mat::default();
    let side = side as i32;
    // Area averaging when shrinking (no aliasing), cubic when enlarging.
    let interpolation = if s >= side {
        imgproc::INTER_AREA
    } else {
        imgproc::INTER_CUBIC
    };
    imgproc::resize(
        &crop,
        &mut out,
        Size::new(side, side),
        0.0,
        0.0,
        interpolation,
    )?;
    if !out.is_continuous() {
        out = out.try_clone()?;
    }
    Ok(out)
}

/// `src` (`half` x `half` BGR) in the top-left quadrant and its mirror
/// images in the other three.
fn mirror_tile(src: &[u8], half: usize) -> Vec<u8> {
    let side = 2 * half;
    let mut out = vec![0u8; side * side * 3];
    for y in 0..side {
        let sy = if y < half { y } else { side - 1 - y };
        for x in 0..side {
            let sx = if x < half { x } else { side - 1 - x };
            let (d, s) = ((y * side + x) * 3, (sy * half + sx) * 3);
            out[d..d + 3].copy_from_slice(&src[s..s + 3]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mirrored_texture_wraps_around_without_a_seam() {
        // A ramp: every step between neighbours is 1 level, also across the
        // mirror lines and where the texture wraps around.
        let half = 4;
        let src: Vec<u8> = (0..half * half)
            .flat_map(|i| {
                let (x, y) = ((i % half) as u8, (i / half) as u8);
                [x, y, x + y]
            })
            .collect();
        let tile = mirror_tile(&src, half);
        let side = 2 * half;
        let at =
            |x: usize, y: usize, c: usize| i16::from(tile[((y % side) * side + x % side) * 3 + c]);
        for y in 0..side {
            for x in 0..side {
                for c in 0..3 {
                    assert!(
                        (at(x + 1, y, c) - at(x, y, c)).abs() <= 1,
                        "({x},{y}) across"
                    );
                    assert!((at(x, y + 1, c) - at(x, y, c)).abs() <= 1, "({x},{y}) down");
                }
            }
        }
        assert_eq!(
            &tile[..3],
            &src[..3],
            "the photo's own corner is the tile's"
        );
    }

    /// A flat `value` grey PNG of `side` x `side` pixels at `path`.
    fn write_grey_png(path: &Path, side: i32, value: f64) {
        let image = Mat::new_rows_cols_with_default(
            side,
            side,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(value),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let written = opencv::imgcodecs::imwrite(path, &image, &opencv::core::Vector::new())
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(written);
    }

    #[test]
    fn a_photo_is_decoded_once_and_again_when_its_file_changes() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("tissue.png");
        write_grey_png(&path, 16, 100.0);
        let load = || photo_tissue(&path, 8).unwrap_or_else(|e| panic!("{e}"));
        let (first, again) = (load(), load());
        assert!(
            Arc::ptr_eq(&first, &again),
            "the second load shares the first"
        );
        assert_eq!(first[0], 100);
        // Another size on disk, so the change shows whatever the clock.
        write_grey_png(&path, 32, 200.0);
        assert_eq!(load()[0], 200, "an edited photo is read again");
    }

    #[test]
    fn a_path_that_is_no_photograph_is_one_line_naming_it() {
        for (path, why) in [
            ("/nonexistent/tissue.jpg", "no such file"),
            ("/", "not a regular file"),
        ] {
            let e = photo_tissue(Path::new(path), 8).err().unwrap_or_default();
            assert!(e.starts_with(path) && e.contains(why), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
