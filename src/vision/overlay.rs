//! Annotated frames in the style of the paper's Fig. 3: the detected contour
//! in black, the centroid as a red dot, the detected box in red and, when the
//! truth is known, the true position as a yellow box.

use anyhow::Result;
use opencv::core::{Mat, Point, Rect, Scalar, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use super::Marker;
use super::frame::to_bgr8;

const BLACK: (f64, f64, f64) = (0.0, 0.0, 0.0);
const RED: (f64, f64, f64) = (0.0, 0.0, 255.0);
const YELLOW: (f64, f64, f64) = (0.0, 255.0, 255.0);
const WHITE: (f64, f64, f64) = (255.0, 255.0, 255.0);

fn bgr(c: (f64, f64, f64)) -> Scalar {
    Scalar::new(c.0, c.1, c.2, 0.0)
}

/// A copy of `frame` with `marker` (and the truth `(u, v, radius)`) drawn
/// on it, and `label` written in the top-left corner.
pub fn annotate(
    frame: &Mat,
    marker: Option<&Marker>,
    truth: Option<(f64, f64, f64)>,
    label: &str,
) -> Result<Mat> {
    let mut out = match to_bgr8(frame)? {
        Some(m) => m.into_owned(),
        None => frame.try_clone()?,
    };
    if let Some((u, v, r)) = truth {
        let half = (r.max(3.0) + 3.0).round() as i32;
        let rect = Rect::new(
            u.round() as i32 - half,
            v.round() as i32 - half,
            2 * half,
            2 * half,
        );
        imgproc::rectangle(&mut out, rect, bgr(YELLOW), 1, imgproc::LINE_8, 0)?;
    }
    if let Some(m) = marker {
        let mut contours = Vector::<Vector<Point>>::new();
        contours.push(m.contour.iter().copied().collect());
        imgproc::draw_contours(
            &mut out,
            &contours,
            -1,
            bgr(BLACK),
            1,
            imgproc::LINE_8,
            &opencv::core::no_array(),
            i32::MAX,
            Point::new(0, 0),
        )?;
        let pad = 3;
        let r = m.bbox;
        let boxed = Rect::new(r.x - pad, r.y - pad, r.width + 2 * pad, r.height + 2 * pad);
        imgproc::rectangle(&mut out, boxed, bgr(RED), 1, imgproc::LINE_8, 0)?;
        // Centroid drawn with 4 bits of sub-pixel precision.
        let c = Point::new((m.u * 16.0).round() as i32, (m.v * 16.0).round() as i32);
        imgproc::circle(&mut out, c, 2 * 16, bgr(RED), -1, imgproc::LINE_AA, 4)?;
    }
    let text = match marker {
        Some(m) => format!("{label}  u={:.1} v={:.1}", m.u, m.v),
        None => format!("{label}  no marker"),
    };
    imgproc::put_text(
        &mut out,
        &text,
        Point::new(8, 20),
        imgproc::FONT_HERSHEY_SIMPLEX,
        0.55,
        bgr(WHITE),
        1,
        imgproc::LINE_AA,
        false,
    )?;
    Ok(out)
}
