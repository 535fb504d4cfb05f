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
