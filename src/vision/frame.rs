//! Frame checks shared by all detectors: turns whatever a camera or file
//! gives into a continuous 8-bit BGR Mat, or says clearly why it cannot.

use std::borrow::Cow;

use anyhow::{Result, bail};
use opencv::core::{CV_8U, CV_16U, Mat};
use opencv::imgproc;
use opencv::prelude::*;

/// Frames narrower or lower than this hold no usable marker: `Ok(None)`.
pub const MIN_SIDE: i32 = 8;

/// A continuous 8-bit, 3-channel BGR view of `frame`, converting grey, BGRA
/// and 16-bit frames. `Ok(None)` for frames too small to hold a marker;
/// `Err` for empty frames and unsupported depths or channel counts.
pub fn to_bgr8(frame: &Mat) -> Result<Option<Cow<'_, Mat>>> {
    if frame.empty() {
        bail!("empty frame (0 x 0 pixels)");
    }
    if frame.dims() != 2 {
        bail!(
            "unsupported frame with {} dimensions: expected 2",
            frame.dims()
        );
    }
    if frame.cols() < MIN_SIDE || frame.rows() < MIN_SIDE {
        return Ok(None);
    }
    let mut m = Cow::Borrowed(frame);
    match frame.depth() {
        CV_8U => {}
        CV_16U => {
            let mut out = Mat::default();
            frame.convert_to(&mut out, CV_8U, 1.0 / 257.0, 0.0)?;
            m = Cow::Owned(out);
        }
        d => bail!(
            "unsupported pixel depth {}: expected 8-bit or 16-bit unsigned",
            depth_name(d)
        ),
    }
    let code = match m.channels() {
        3 => None,
        1 => Some(imgproc::COLOR_GRAY2BGR),
        4 => Some(imgproc::COLOR_BGRA2BGR),
        c => bail!("unsupported frame with {c} channels: expected 1, 3 or 4"),
    };
    if let Some(code) = code {
        let mut out = Mat::default();
        imgproc::cvt_color(&*m, &mut out, code, 0)?;
        m = Cow::Owned(out);
    }
    if !m.is_continuous() {
        m = Cow::Owned(m.try_clone()?);
    }
    Ok(Some(m))
}

fn depth_name(depth: i32) -> &'static str {
    match depth {
        opencv::core::CV_8S => "8-bit signed",
        opencv::core::CV_16S => "16-bit signed",
        opencv::core::CV_32S => "32-bit integer",
        opencv::core::CV_32F => "32-bit float",
        opencv::core::CV_64F => "64-bit float",
        _ => "unknown",
    }
}
