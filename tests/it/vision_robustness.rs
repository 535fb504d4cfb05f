//! Odd frames give a clear error or `None`, never a panic, for every method.

use opencv::core::{CV_8UC1, CV_8UC2, CV_8UC3, CV_8UC4, CV_16UC3, CV_32FC3, Mat, Rect, Scalar};
use opencv::imgcodecs;
use opencv::prelude::*;

use ctrvs::config::{Config, DetectorMethod};
use ctrvs::sim::{MarkerView, RenderStyle, Renderer};
use ctrvs::vision::{self, ALL_METHODS, Detector};

fn all_detectors() -> Vec<Box<dyn Detector + Send>> {
    let c = Config::default().detector;
    let mut v: Vec<_> = ALL_METHODS
        .iter()
        .map(|m| vision::detector_for(*m, &c, false))
        .collect();
    v.push(vision::detector_from_config(&c));
    v
}

/// The detector's answer, panicking with its name on an error.
fn run(d: &mut Box<dyn Detector + Send>, frame: &Mat) -> Option<vision::Marker> {
    match d.detect(frame) {
        Ok(m) => m,
        Err(e) => panic!("{}: {e:#}", d.name()),
    }
}

/// The detector's error, panicking with its name when there is none.
fn fail(d: &mut Box<dyn Detector + Send>, frame: &Mat) -> anyhow::Error {
    match d.detect(frame) {
        Ok(_) => panic!("{}: expected an error", d.name()),
        Err(e) => e,
    }
}

fn spot_frame() -> (Mat, (f64, f64)) {
    let mut r = Renderer::new(720, 576, 3, RenderStyle::default());
    let view = MarkerView {
        pixel: Some((300.5, 250.25)),
        depth_mm: 100.0,
        radius_px: 7.0,
        visible: true,
    };
    let (img, t) = r.render(&view, 0).expect("render");
    (img, (t.u, t.v))
}

#[test]
fn empty_frame_is_a_clear_error() {
    for mut d in all_detectors() {
        let err = d.detect(&Mat::default()).expect_err(d.name());
        assert!(
            err.to_string().contains("empty frame"),
            "{}: {err}",
            d.name()
        );
    }
}

#[test]
fn tiny_frames_have_no_marker() {
    for (w, h) in [(1, 1), (3, 7), (7, 200)] {
        let m = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(255.0)).expect("mat");
        for mut d in all_detectors() {
            assert!(run(&mut d, &m).is_none(), "{} {w}x{h}", d.name());
        }
    }
}

#[test]
fn small_but_usable_frames_do_not_panic() {
    for (w, h) in [
        (8, 8),
        (9, 13),
        (16, 600),
        (18, 18),
        (24, 24),
        (40, 31),
        (64, 48),
        (33, 700),
    ] {
        let m = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::new(60.0, 60.0, 255.0, 0.0))
            .expect("mat");
        for mut d in all_detectors() {
            let _ = run(&mut d, &m);
        }
    }
}

#[test]
fn unsupported_depths_and_channels_are_errors() {
    let float = Mat::new_rows_cols_with_default(64, 64, CV_32FC3, Scalar::all(0.5)).expect("mat");
    let two = Mat::new_rows_cols_with_default(64, 64, CV_8UC2, Scalar::all(9.0)).expect("mat");
    for mut d in all_detectors() {
        let e = fail(&mut d, &float).to_string();
        assert!(e.contains("32-bit float"), "{}: {e}", d.name());
        let e = fail(&mut d, &two).to_string();
        assert!(e.contains("2 channels"), "{}: {e}", d.name());
    }
}

#[test]
fn grayscale_frames_are_accepted() {
    let (img, _) = spot_frame();
    let mut grey = Mat::default();
    opencv::imgproc::cvt_color(&img, &mut grey, opencv::imgproc::COLOR_BGR2GRAY, 0).expect("grey");
    assert_eq!(grey.typ(), CV_8UC1);
    for mut d in all_detectors() {
        // No colour: the halo check of intensity+gradient rejects the spot;
        // what matters is a clean answer.
        let _ = run(&mut d, &grey);
    }
}

#[test]
fn sixteen_bit_and_bgra_frames_find_the_spot() {
    let (img, (u, v)) = spot_frame();
    let mut wide = Mat::default();
    img.convert_to(&mut wide, CV_16UC3, 257.0, 0.0)
        .expect("16-bit");
    let mut bgra = Mat::default();
    opencv::imgproc::cvt_color(&img, &mut bgra, opencv::imgproc::COLOR_BGR2BGRA, 0).expect("bgra");
    assert_eq!(bgra.typ(), CV_8UC4);
    let c = Config::default().detector;
    for frame in [&wide, &bgra] {
        let mut d = vision::detector_for(DetectorMethod::IntensityGradient, &c, false);
        let m = d.detect(frame).expect("detect").expect("spot");
        assert!(
            (m.u - u).hypot(m.v - v) < 1.5,
            "{:?} vs {u},{v}",
            (m.u, m.v)
        );
    }
}

#[test]
fn cropped_frames_work_in_their_own_coordinates() {
    let (img, (u, v)) = spot_frame();
    let roi = Mat::roi(&img, Rect::new(200, 150, 300, 300)).expect("roi");
    let roi = roi.try_clone().expect("clone");
    let c = Config::default().detector;
    let mut d = vision::detector_for(DetectorMethod::IntensityGradient, &c, false);
    let m = d.detect(&roi).expect("detect").expect("spot");
    assert!((m.u + 200.0 - u).hypot(m.v + 150.0 - v) < 1.5);
}

#[test]
fn corrupt_image_files_read_as_empty_and_are_a_clear_error() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("broken.png");
    std::fs::write(&path, b"\x89PNG\r\n\x1a\nthis is not really a png").expect("write");
    let img = imgcodecs::imread(&path, imgcodecs::IMREAD_UNCHANGED).unwrap_or_default();
    for mut d in all_detectors() {
        assert!(d.detect(&img).is_err(), "{}", d.name());
    }
}

#[test]
fn saturated_and_black_frames_do_not_panic() {
    for value in [0.0, 255.0] {
        let m =
            Mat::new_rows_cols_with_default(576, 720, CV_8UC3, Scalar::all(value)).expect("mat");
        for mut d in all_detectors() {
            let _ = run(&mut d, &m);
        }
    }
}

/// A frame with a spot and no highlights (MR and BD then find the spot)
/// scaled to `w` x `h` (bilinear), and the spot's centre there.
fn scaled_spot_frame(w: i32, h: i32) -> (Mat, (f64, f64)) {
    let style = RenderStyle {
        highlights: 0,
        ..RenderStyle::default()
    };
    let view = MarkerView {
        pixel: Some((300.5, 250.25)),
        depth_mm: 100.0,
        radius_px: 7.0,
        visible: true,
    };
    let (img, t) = Renderer::new(720, 576, 3, style)
        .render(&view, 0)
        .expect("render");
    let (u, v) = (t.u, t.v);
    let mut big = Mat::default();
    opencv::imgproc::resize(
        &img,
        &mut big,
        opencv::core::Size::new(w, h),
        0.0,
        0.0,
        opencv::imgproc::INTER_LINEAR,
    )
    .expect("resize");
    let (sx, sy) = (f64::from(w) / 720.0, f64::from(h) / 576.0);
    (big, ((u + 0.5) * sx - 0.5, (v + 0.5) * sy - 0.5))
}

/// Issue 9 row 5: BD on an 8000 x 8000 frame asked for 25.6 GB (one byte per
/// pair of 160 000 superpixels) and aborted; a 4000 x 3000 frame took a
/// minute. Large frames are now shrunk to at most MAX_SUPERPIXELS regions,
/// and the marker comes back in full-frame pixels.
#[test]
fn saliency_methods_bound_their_work_on_huge_frames() {
    use ctrvs::vision::superpixels::{MAX_SUPERPIXELS, segment, shrink_plan};
    let c = Config::default().detector;
    for (w, h) in [(720, 576), (4000, 3000), (8000, 8000)] {
        let (frame, (u, v)) = scaled_spot_frame(w, h);
        let plan = shrink_plan(w, h, c.saliency_downsample, c.superpixel_size_px).expect("plan");
        assert_eq!(plan.factor > c.saliency_downsample, w > 720, "{plan:?}");
        let (_, sp) = segment(&frame, c.saliency_downsample, c.superpixel_size_px)
            .expect("segment")
            .expect("superpixels");
        assert!(
            sp.len() <= 4 * MAX_SUPERPIXELS + 1,
            "{} superpixels",
            sp.len()
        );
        // The spot's radius here is 7 px times the scale.
        let tolerance = 7.0 * f64::from(w) / 720.0;
        for m in [DetectorMethod::Mr, DetectorMethod::Bd] {
            let mut d = vision::detector_for(m, &c, false);
            let found = run(&mut d, &frame).expect("a marker");
            assert!(
                (found.u - u).hypot(found.v - v) < tolerance,
                "{} on {w} x {h}: {:?} vs {u:.1},{v:.1}",
                d.name(),
                (found.u, found.v)
            );
        }
    }
}
