//! The tracked detector the runtime calls: follows a moving spot inside its
//! window, falls back to the full frame, drops the track when the spot goes.

use ctrvs::config::Config;
use ctrvs::sim::{MarkerView, RenderStyle, Renderer};
use ctrvs::vision::tracked::{Scope, Tracked};
use ctrvs::vision::{Detector, detector_from_config};

fn view(u: f64, v: f64) -> MarkerView {
    MarkerView {
        pixel: Some((u, v)),
        depth_mm: 120.0,
        radius_px: 6.0,
        visible: true,
    }
}

#[test]
fn follows_a_moving_spot_in_its_window() {
    let config = Config::default();
    let mut r = Renderer::new(720, 576, 9, RenderStyle::default());
    let mut t = Tracked::new(&config.detector);
    for k in 0..40 {
        let (u, v) = (150.0 + 9.3 * f64::from(k), 120.0 + 5.1 * f64::from(k));
        let (img, _) = r.render(&view(u, v), u64::from(k as u32)).expect("render");
        let m = t.detect(&img).expect("detect").expect("marker");
        assert!(
            (m.u - u).hypot(m.v - v) < 1.5,
            "frame {k}: {:?} vs {u},{v}",
            (m.u, m.v)
        );
        if k == 0 {
            assert_eq!(t.last_scope(), Scope::Full);
        } else {
            assert!(matches!(t.last_scope(), Scope::Window(_)), "frame {k}");
        }
    }
}

#[test]
fn falls_back_to_the_full_frame_after_a_jump_and_drops_a_lost_track() {
    let config = Config::default();
    let mut r = Renderer::new(720, 576, 9, RenderStyle::default());
    let mut t = Tracked::new(&config.detector);
    let (a, _) = r.render(&view(100.0, 100.0), 0).expect("render");
    let (b, _) = r.render(&view(600.0, 450.0), 1).expect("render");
    assert!(t.detect(&a).expect("a").is_some());
    let m = t.detect(&b).expect("b").expect("found after jump");
    assert!((m.u - 600.0).hypot(m.v - 450.0) < 1.5);
    assert_eq!(t.last_scope(), Scope::Full);
    let gone = MarkerView {
        pixel: None,
        depth_mm: 0.0,
        radius_px: 6.0,
        visible: false,
    };
    let (c, _) = r.render(&gone, 2).expect("render");
    assert!(t.detect(&c).expect("c").is_none());
    assert_eq!(t.last_position(), None);
}

#[test]
fn detector_from_config_is_the_tracked_intensity_gradient() {
    let config = Config::default();
    let d = detector_from_config(&config.detector);
    assert_eq!(d.name(), "intensity-gradient-tracked");
}

/// `detector.track_score_min`: a floor so strict that only the best frame
/// of a moving spot reaches it acquires the track there; the frames after
/// it score lower, and only the laxer floor inside the window keeps them.
#[test]
fn a_lax_window_floor_keeps_a_track_that_the_strict_floor_acquired() {
    use ctrvs::vision::IntensityGradient;
    let mut r = Renderer::new(720, 576, 9, RenderStyle::default());
    let frames: Vec<_> = (0..36)
        .map(|k| {
            let (u, v) = (200.0 + 3.0 * f64::from(k), 150.0 + 2.0 * f64::from(k));
            let (img, _) = r.render(&view(u, v), 100 + k as u64).expect("render");
            (img, (u, v))
        })
        .collect();
    // Every frame's score, with no floor.
    let mut config = Config::default();
    config.detector.spot_score_min = 0.0;
    let mut plain = IntensityGradient::new(&config.detector);
    let scores: Vec<f64> = frames[..30]
        .iter()
        .map(|(img, _)| plain.detect(img).expect("detect").expect("a spot").score)
        .collect();
    let (best, &floor) = scores
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .expect("scores");
    config.detector.spot_score_min = floor;
    let next = &frames[best + 1..best + 6];
    // Frame by frame at that floor, none of the next frames is a marker.
    let mut strict = IntensityGradient::new(&config.detector);
    assert!(
        next.iter()
            .all(|(img, _)| strict.detect(img).expect("detect").is_none())
    );
    // Tracked with the same floor everywhere (the default): the track is
    // acquired and then lost.
    let mut same = Tracked::new(&config.detector);
    assert!(same.detect(&frames[best].0).expect("detect").is_some());
    assert!(same.detect(&next[0].0).expect("detect").is_none());
    // With a lax floor in the window the track holds, at the right place.
    config.detector.track_score_min = 0.0;
    let mut lax = Tracked::new(&config.detector);
    assert!(lax.detect(&frames[best].0).expect("detect").is_some());
    for (img, (u, v)) in next {
        let m = lax
            .detect(img)
            .expect("detect")
            .expect("kept in the window");
        assert!(
            (m.u - u).hypot(m.v - v) < 1.5,
            "{:?} vs {u},{v}",
            (m.u, m.v)
        );
        assert!(matches!(lax.last_scope(), Scope::Window(_)));
    }
}
