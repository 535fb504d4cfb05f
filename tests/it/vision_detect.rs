//! Detectors on synthetic frames with known ground truth.

use opencv::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use ctrvs::config::{Config, DetectorMethod};
use ctrvs::sim::scenes::random_view;
use ctrvs::sim::{RenderStyle, Renderer};
use ctrvs::vision;

fn success_rate(method: DetectorMethod, tracked: bool, n: u64) -> f64 {
    let config = Config::default();
    let mut renderer = Renderer::new(720, 576, 7, RenderStyle::default());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut det = vision::detector_for(method, &config.detector, tracked);
    let mut ok = 0;
    for i in 0..n {
        let view = random_view(&config, &mut rng);
        let (img, truth) = renderer.render(&view, i).expect("render");
        assert_eq!(img.cols(), 720);
        let found = det.detect(&img).expect("detect");
        let good = match (found, truth.visible) {
            (None, false) => true,
            (Some(m), true) => {
                (m.u - truth.u).hypot(m.v - truth.v) <= (0.5 * truth.radius_px).max(5.0)
            }
            _ => false,
        };
        ok += u32::from(good);
    }
    f64::from(ok) / n as f64
}

#[test]
fn intensity_gradient_finds_the_spot_on_default_frames() {
    let rate = success_rate(DetectorMethod::IntensityGradient, false, 60);
    assert!(rate >= 0.95, "success rate {rate}");
}

#[test]
fn tracked_matches_full_frame_on_default_frames() {
    let rate = success_rate(DetectorMethod::IntensityGradient, true, 60);
    assert!(rate >= 0.95, "success rate {rate}");
}

fn no_spot_frame() -> opencv::core::Mat {
    let style = RenderStyle {
        highlights: 12,
        ..RenderStyle::default()
    };
    let mut renderer = Renderer::new(720, 576, 5, style);
    let view = ctrvs::sim::MarkerView {
        pixel: None,
        depth_mm: 0.0,
        radius_px: 5.0,
        visible: false,
    };
    renderer.render(&view, 0).expect("render").0
}

#[test]
fn highlights_alone_are_not_a_marker() {
    let config = Config::default();
    let img = no_spot_frame();
    for tracked in [false, true] {
        let mut det =
            vision::detector_for(DetectorMethod::IntensityGradient, &config.detector, tracked);
        assert!(det.detect(&img).expect("detect").is_none());
    }
    // The intensity baseline has no such check and reports a highlight.
    let mut det = vision::detector_for(DetectorMethod::Intensity, &config.detector, false);
    assert!(det.detect(&img).expect("detect").is_some());
}

/// A default frame with the spot at (200, 200) and a copy of it (with its
/// halo and the tissue around) pasted at (520, 400).
fn two_spot_frame() -> opencv::core::Mat {
    let mut renderer = Renderer::new(720, 576, 8, RenderStyle::default());
    let view = ctrvs::sim::MarkerView {
        pixel: Some((200.0, 200.0)),
        depth_mm: 100.0,
        radius_px: 8.0,
        visible: true,
    };
    let (mut img, _) = renderer.render(&view, 0).expect("render");
    let patch = opencv::core::Mat::roi(&img, opencv::core::Rect::new(160, 160, 80, 80))
        .expect("roi")
        .try_clone()
        .expect("clone");
    let mut dst = opencv::core::Mat::roi_mut(&mut img, opencv::core::Rect::new(480, 360, 80, 80))
        .expect("roi");
    patch.copy_to(&mut dst).expect("copy");
    img
}

#[test]
fn two_alike_spots_make_the_detector_abstain_with_a_reason() {
    let config = Config::default();
    let img = two_spot_frame();
    let mut det = vision::detector_for(DetectorMethod::IntensityGradient, &config.detector, false);
    assert!(det.detect(&img).expect("detect").is_none());
    let why = det.abstention().expect("a reason");
    assert!(why.contains("two candidates score alike"), "{why}");
    // Without abstention one of the two is reported.
    let mut config = Config::default();
    config.detector.abstain_log_odds = 0.0;
    let mut det = vision::detector_for(DetectorMethod::IntensityGradient, &config.detector, false);
    let m = det.detect(&img).expect("detect").expect("a spot");
    let d = |u: f64, v: f64| (m.u - u).hypot(m.v - v);
    assert!(
        d(200.0, 200.0) < 2.0 || d(520.0, 400.0) < 2.0,
        "{:?}",
        (m.u, m.v)
    );
    assert!(det.abstention().is_none());
}

#[test]
fn without_score_floor_or_abstention_the_best_highlight_is_reported() {
    let mut config = Config::default();
    config.detector.spot_score_min = 0.0;
    config.detector.abstain_log_odds = 0.0;
    let img = no_spot_frame();
    let mut det = vision::detector_for(DetectorMethod::IntensityGradient, &config.detector, false);
    let m = det.detect(&img).expect("detect").expect("a highlight");
    // The score is the probability that the candidate is the spot: low.
    assert!(m.score > 0.0 && m.score < Config::default().detector.spot_score_min);
    assert!(m.area >= 1.0);
}

#[test]
fn centroid_is_sub_pixel_on_a_clean_spot() {
    let config = Config::default();
    let mut renderer = Renderer::new(720, 576, 8, RenderStyle::default());
    let mut det = vision::detector_for(DetectorMethod::IntensityGradient, &config.detector, false);
    for (k, (u, v)) in [(100.25, 80.75), (360.5, 288.1), (650.9, 500.3)]
        .into_iter()
        .enumerate()
    {
        let view = ctrvs::sim::MarkerView {
            pixel: Some((u, v)),
            depth_mm: 100.0,
            radius_px: 8.0,
            visible: true,
        };
        let (img, _) = renderer.render(&view, k as u64).expect("render");
        let m = det.detect(&img).expect("detect").expect("spot");
        assert!(
            (m.u - u).hypot(m.v - v) < 0.5,
            "{:?} vs {u},{v}",
            (m.u, m.v)
        );
        assert!(
            m.bbox
                .contains(opencv::core::Point::new(u as i32, v as i32))
        );
        assert!(!m.contour.is_empty());
    }
}

/// `detector.field_of_view_px`: what lies outside the endoscope's disc is
/// not searched, full frame and tracked alike. A clean spot in a corner is
/// found without the setting and not with a disc that leaves the corner
/// out, while a spot inside the disc still is.
#[test]
fn nothing_outside_the_field_of_view_is_a_marker() {
    let mut config = Config::default();
    let mut renderer = Renderer::new(720, 576, 8, RenderStyle::default());
    let frame = |renderer: &mut Renderer, (u, v): (f64, f64), k: u64| {
        let view = ctrvs::sim::MarkerView {
            pixel: Some((u, v)),
            depth_mm: 100.0,
            radius_px: 8.0,
            visible: true,
        };
        renderer.render(&view, k).expect("render").0
    };
    let corner = frame(&mut renderer, (60.0, 50.0), 0);
    let centre = frame(&mut renderer, (400.0, 300.0), 1);
    for tracked in [false, true] {
        let mut det =
            vision::detector_for(DetectorMethod::IntensityGradient, &config.detector, tracked);
        let m = det
            .detect(&corner)
            .expect("detect")
            .expect("the corner spot, no disc set");
        assert!((m.u - 60.0).hypot(m.v - 50.0) < 2.0, "{:?}", (m.u, m.v));
    }
    config.detector.field_of_view_px = vec![360.0, 288.0, 300.0];
    ctrvs::config::validate::validate(&config).expect("a valid disc");
    for tracked in [false, true] {
        let mut det =
            vision::detector_for(DetectorMethod::IntensityGradient, &config.detector, tracked);
        let found = det.detect(&corner).expect("detect");
        assert!(found.is_none(), "outside the disc: {found:?}");
        let m = det
            .detect(&centre)
            .expect("detect")
            .expect("the spot inside the disc");
        assert!((m.u - 400.0).hypot(m.v - 300.0) < 2.0, "{:?}", (m.u, m.v));
    }
}
