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
