//! The simulated plant: kinematics, projection, obstacles, renderer, mock rig.

use nalgebra::{Matrix2x3, Vector3};
use opencv::prelude::*;

use ctrvs::config::{Config, ObstacleConfig};
use ctrvs::hw::{Camera, FaultPlan, MockRig, Motors};
use ctrvs::sim::{CtrKinematics, MarkerView, Plant, RenderStyle, Renderer};
use ctrvs::units::JointVector;

#[test]
fn straight_tubes_match_closed_form() {
    let k = CtrKinematics {
        outer_curvature: 0.0,
        inner_curvature: 0.0,
    };
    for (s1, s2, th) in [(50.0, 50.0, 0.0), (10.0, 0.0, 2.0), (80.0, 35.5, -1.0)] {
        let p = k.tip_pose(&JointVector::new(s1, s2, th));
        assert!((p.position - Vector3::new(0.0, 0.0, s1 + s2)).norm() < 1e-12);
        assert!((p.rotation.column(2) - Vector3::z()).norm() < 1e-12);
    }
}

#[test]
fn curved_inner_tube_matches_closed_form_arc() {
    let kappa = 0.0125;
    let k = CtrKinematics {
        outer_curvature: 0.0,
        inner_curvature: kappa,
    };
    for theta in [0.0, 0.7, -2.0] {
        let (s1, s2) = (50.0, 50.0);
        let p = k.tip_pose(&JointVector::new(s1, s2, theta));
        let phi: f64 = kappa * s2;
        let radial = (1.0 - phi.cos()) / kappa;
        let expected = Vector3::new(
            radial * theta.cos(),
            radial * theta.sin(),
            s1 + phi.sin() / kappa,
        );
        assert!(
            (p.position - expected).norm() < 1e-9,
            "theta {theta}: {:?} vs {expected:?}",
            p.position
        );
        let tangent = Vector3::new(phi.sin() * theta.cos(), phi.sin() * theta.sin(), phi.cos());
        assert!((p.rotation.column(2) - tangent).norm() < 1e-9);
    }
}

#[test]
fn tip_pose_is_continuous_in_q() {
    let k = CtrKinematics {
        outer_curvature: 0.0,
        inner_curvature: 0.0125,
    };
    let h = 1e-4;
    for s2 in [0.0, 1.0, 20.0, 50.0, 90.0] {
        for theta in [-3.0, 0.0, 1.5] {
            let q = JointVector::new(50.0, s2, theta);
            let p0 = k.tip_pose(&q);
            for i in 0..3 {
                let mut dq = q;
                dq[i] += h;
                let p1 = k.tip_pose(&dq);
                assert!(
                    (p1.position - p0.position).norm() < 50.0 * h,
                    "jump in position at {q:?} joint {i}"
                );
                assert!(
                    (p1.rotation - p0.rotation).norm() < 10.0 * h,
                    "jump in rotation at {q:?} joint {i}"
                );
            }
        }
    }
}

fn image_jacobian(plant: &Plant, q: &JointVector) -> Matrix2x3<f64> {
    let mut j = Matrix2x3::zeros();
    let h = [1e-3, 1e-3, 1e-5];
    for i in 0..3 {
        let (mut a, mut b) = (*q, *q);
        a[i] += h[i];
        b[i] -= h[i];
        let (ua, va) = plant.view_at(&a).pixel.unwrap_or_default();
        let (ub, vb) = plant.view_at(&b).pixel.unwrap_or_default();
        j[(0, i)] = (ua - ub) / (2.0 * h[i]);
        j[(1, i)] = (va - vb) / (2.0 * h[i]);
    }
    j
}

#[test]
fn image_jacobian_at_table2_start_has_full_rank() {
    let config = Config::default();
    let plant = Plant::new(&config);
    let view = plant.view();
    assert!(
        view.visible,
        "marker must be in view at the start: {view:?}"
    );
    let j = image_jacobian(&plant, &plant.joints());
    let sv = j.svd(false, false).singular_values;
    let (smax, smin) = (sv.max(), sv.min());
    assert!(smin > 1.0, "smallest singular value {smin} px/unit");
    assert!(smax / smin < 1e3, "cond {}", smax / smin);
}

#[test]
fn point_on_optical_axis_projects_to_principal_point() {
    let config = Config::default();
    let mut plant = Plant::new(&config);
    let tip = plant.tip_pose();
    let on_axis = tip.position + tip.rotation.column(2) * 40.0;
    plant.set_marker(on_axis);
    let (u, v) = plant.view().pixel.unwrap_or_default();
    assert!(
        (u - config.camera.cx).abs() < 1e-9 && (v - config.camera.cy).abs() < 1e-9,
        "({u}, {v})"
    );
}

/// A channel whose +x wall touches the tip at the Table 2 start.
fn config_with_wall_at_tip() -> Config {
    let mut config = Config::default();
    let tip = Plant::new(&config).tip_pose().position;
    let half_width = 8.0;
    config.plant.obstacles.push(ObstacleConfig::Channel {
        center_xy_mm: [tip.x + 0.05 - half_width, 0.0],
        entry_z_mm: tip.z - 20.0,
        length_mm: 32.0,
        width_mm: 2.0 * half_width,
        height_mm: 9.0,
    });
    config
}

#[test]
fn move_into_channel_wall_gives_at_most_five_percent_of_free_motion() {
    let push = JointVector::new(0.0, 2.0, 0.0);
    let mut free = Plant::new(&Config::default());
    let before = free.tip_pose().position;
    free.actuate(&push);
    let free_motion = (free.tip_pose().position - before).norm();

    let mut confined = Plant::new(&config_with_wall_at_tip());
    let before = confined.tip_pose().position;
    confined.actuate(&push);
    let confined_motion = (confined.tip_pose().position - before).norm();

    assert!(free_motion > 1.0, "free motion {free_motion} mm");
    assert!(
        confined_motion <= 0.05 * free_motion,
        "{confined_motion} mm vs free {free_motion} mm"
    );
    assert_eq!(confined.motor_position(), push, "the motor still turned");
}

#[test]
fn motion_away_from_the_wall_is_not_blocked() {
    let pull = JointVector::new(0.0, -2.0, 0.0);
    let mut free = Plant::new(&Config::default());
    let mut confined = Plant::new(&config_with_wall_at_tip());
    free.actuate(&pull);
    confined.actuate(&pull);
    assert!((free.tip_pose().position - confined.tip_pose().position).norm() < 1e-9);
}

#[test]
fn backlash_absorbs_a_reversal() {
    let mut config = Config::default();
    config.plant.backlash_rad = [0.0, 0.4, 0.0];
    let mut plant = Plant::new(&config);
    plant.actuate(&JointVector::new(0.0, 1.0, 0.0));
    let after_forward = plant.joints();
    plant.actuate(&JointVector::new(0.0, -0.3, 0.0));
    assert!(
        (plant.joints() - after_forward).norm() < 1e-12,
        "reversal inside the backlash moved the tube"
    );
}

#[test]
fn deadband_ignores_tiny_steps() {
    let mut config = Config::default();
    config.plant.deadband_rad = [0.01, 0.01, 0.01];
    let mut plant = Plant::new(&config);
    let start = plant.joints();
    plant.actuate(&JointVector::new(0.005, -0.005, 0.009));
    assert_eq!(plant.joints(), start);
}

#[test]
fn noise_is_bounded_and_seeded() {
    let mut config = Config::default();
    config.plant.noise_px = 5.0;
    let truth = Plant::new(&config).view().pixel.unwrap_or_default();
    let draws = |seed: u64| {
        let mut c = config.clone();
        c.plant.seed = seed;
        let mut p = Plant::new(&c);
        (0..200)
            .map(|_| p.noisy_observation().unwrap_or_default())
            .collect::<Vec<_>>()
    };
    let a = draws(7);
    assert_eq!(a, draws(7));
    assert_ne!(a, draws(8));
    assert!(
        a.iter()
            .all(|(u, v)| (u - truth.0).abs() <= 5.0 && (v - truth.1).abs() <= 5.0)
    );
    assert!(
        a.iter().any(|(u, _)| (u - truth.0).abs() > 3.0),
        "noise should use its range"
    );
}

#[test]
fn moving_target_follows_a_sinusoid() {
    let mut config = Config::default();
    config.plant.target_motion.amplitude_mm = [0.0, 2.0, 0.0];
    config.plant.target_motion.frequency_hz = 0.25;
    let mut plant = Plant::new(&config);
    let m0 = plant.marker_world();
    plant.advance_time(1.0); // a quarter period: the peak
    assert!((plant.marker_world() - m0 - Vector3::new(0.0, 2.0, 0.0)).norm() < 1e-9);
}

fn spot_view(u: f64, v: f64, radius_px: f64) -> MarkerView {
    MarkerView {
        pixel: Some((u, v)),
        depth_mm: 80.0,
        radius_px,
        visible: true,
    }
}

#[test]
fn rendered_spot_centroid_is_within_one_pixel_of_truth() {
    let mut renderer = Renderer::new(720, 576, 3, RenderStyle::default());
    for (u, v) in [
        (501.3, 407.8),
        (320.0, 240.0),
        (100.6, 60.2),
        (650.25, 500.75),
    ] {
        let (with_spot, truth) = renderer
            .render(&spot_view(u, v, 8.4), 5)
            .unwrap_or_else(|e| panic!("{e}"));
        let no_spot = MarkerView {
            pixel: None,
            visible: false,
            ..spot_view(u, v, 8.4)
        };
        let (without, _) = renderer
            .render(&no_spot, 5)
            .unwrap_or_else(|e| panic!("{e}"));
        let a = with_spot.data_bytes().unwrap_or_default();
        let b = without.data_bytes().unwrap_or_default();
        let (mut sw, mut su, mut sv) = (0.0, 0.0, 0.0);
        for (i, (pa, pb)) in a.chunks_exact(3).zip(b.chunks_exact(3)).enumerate() {
            let w: f64 = (0..3)
                .map(|c| (f64::from(pa[c]) - f64::from(pb[c])).abs())
                .sum();
            let (x, y) = ((i % 720) as f64, (i / 720) as f64);
            sw += w;
            su += w * x;
            sv += w * y;
        }
        let (cu, cv) = (su / sw, sv / sw);
        assert!(truth.visible);
        assert!(
            (cu - truth.u).hypot(cv - truth.v) <= 1.0,
            "centroid ({cu:.2}, {cv:.2}) vs truth ({u}, {v})"
        );
    }
}

#[test]
fn frames_are_identical_for_the_same_seed_and_differ_across_seeds() {
    let render = |seed: u64| {
        let mut r = Renderer::new(720, 576, seed, RenderStyle::default());
        r.render(&spot_view(400.0, 300.0, 6.0), 9)
            .map(|(m, _)| m.data_bytes().unwrap_or_default().to_vec())
    };
    let a = render(11).unwrap_or_default();
    assert_eq!(a.len(), 720 * 576 * 3);
    assert_eq!(a, render(11).unwrap_or_default());
    assert_ne!(a, render(12).unwrap_or_default());
}

#[test]
fn spot_outside_the_image_is_not_visible() {
    let config = Config::default();
    let mut renderer = Renderer::new(720, 576, 1, RenderStyle::default());
    let view = MarkerView {
        pixel: Some((-30.0, 100.0)),
        depth_mm: 80.0,
        radius_px: 8.0,
        visible: false,
    };
    let (_, truth) = renderer.render(&view, 0).unwrap_or_else(|e| panic!("{e}"));
    assert!(!truth.visible);
    assert_eq!(config.camera.width, 720);
}

#[test]
fn mock_rig_moves_the_plant_through_the_traits() {
    let config = Config::default();
    let rig = MockRig::new(&config);
    let mut motors = rig.motors();
    let mut camera = rig.geometry_camera(&config);
    let before = camera
        .grab()
        .ok()
        .flatten()
        .and_then(|f| f.sim_marker)
        .unwrap_or_default();
    let sent = motors
        .start_move(&JointVector::new(0.0, 0.5, 0.0))
        .unwrap_or_default();
    assert_eq!(sent, JointVector::new(0.0, 0.5, 0.0));
    let after = camera
        .grab()
        .ok()
        .flatten()
        .and_then(|f| f.sim_marker)
        .unwrap_or_default();
    assert!(
        (after.0 - before.0).hypot(after.1 - before.1) > 1.0,
        "the marker should move in the image"
    );
    let status = motors.poll().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(status.position_rad, Some(JointVector::new(0.0, 0.5, 0.0)));
}

#[test]
fn mock_faults_stuck_joint_dropped_frames_marker_lost_link() {
    let config = Config::default();
    let rig = MockRig::new(&config);
    let mut motors = rig.motors();
    let mut camera = rig.geometry_camera(&config);

    *rig.faults() = FaultPlan {
        stuck_joint: Some(1),
        ..FaultPlan::default()
    };
    let q0 = rig.plant().joints();
    motors
        .start_move(&JointVector::new(0.0, 1.0, 0.0))
        .unwrap_or_default();
    assert_eq!(rig.plant().joints(), q0, "a stuck joint does not move");
    assert_eq!(
        motors.poll().ok().and_then(|s| s.position_rad),
        Some(JointVector::new(0.0, 1.0, 0.0))
    );

    *rig.faults() = FaultPlan {
        drop_every_n_frames: 2,
        ..FaultPlan::default()
    };
    let grabs: Vec<bool> = (0..4)
        .map(|_| camera.grab().ok().flatten().is_some())
        .collect();
    assert_eq!(grabs, [true, false, true, false]);

    *rig.faults() = FaultPlan {
        marker_lost: true,
        ..FaultPlan::default()
    };
    let frame = camera.grab().ok().flatten();
    assert!(frame.is_some_and(|f| f.sim_marker.is_none() && f.truth.is_some_and(|t| !t.visible)));

    *rig.faults() = FaultPlan {
        link_down: true,
        ..FaultPlan::default()
    };
    assert!(motors.poll().is_err());
    assert!(motors.stop().is_err());
    assert!(
        rig.events()
            .iter()
            .any(|e| e.kind == ctrvs::hw::mock::MotorEventKind::Stop),
        "the stop attempt is logged"
    );
}

#[test]
fn mock_camera_renders_frames_with_truth() {
    let config = Config::default();
    let rig = MockRig::new(&config);
    let mut camera = rig
        .camera(&config, RenderStyle::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let frame = camera
        .grab()
        .ok()
        .flatten()
        .unwrap_or_else(|| panic!("no frame"));
    assert_eq!((frame.image.cols(), frame.image.rows()), (720, 576));
    let truth = frame.truth.unwrap_or_else(|| panic!("no truth"));
    assert!(truth.visible);
    let (u, v) = frame.sim_marker.unwrap_or_default();
    assert!((u - truth.u).abs() < 1e-9 && (v - truth.v).abs() < 1e-9);
}

/// Issue #9 row 3: `noise_px = 1e308` panicked the capture thread inside
/// the plant (`random_range` on a non-finite width). Validation refuses the
/// value; a plant built without validation loses the marker instead.
#[test]
fn unsampleable_noise_loses_the_marker_instead_of_panicking() {
    let mut config = Config::default();
    config.plant.noise_px = 1e308;
    let mut plant = Plant::new(&config);
    assert!(plant.view().visible, "the default marker is in view");
    assert_eq!(plant.noisy_observation(), None);
}

/// The frozen-feed check rests on this: a live rendered camera never
/// repeats an image, even of a robot standing still (sensor noise), and a
/// frozen one repeats it exactly, frame numbers going on.
#[test]
fn a_live_camera_never_repeats_an_image_and_a_frozen_one_always_does() {
    let config = Config::default();
    let rig = MockRig::new(&config);
    let mut camera = rig
        .camera(&config, ctrvs::sim::RenderStyle::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let mut grab = || {
        camera
            .grab()
            .ok()
            .flatten()
            .unwrap_or_else(|| panic!("no frame"))
    };
    let live: Vec<_> = (0..20).map(|_| grab().fingerprint()).collect();
    assert!(live.iter().all(Option::is_some), "{live:?}");
    for pair in live.windows(2) {
        assert_ne!(pair[0], pair[1], "two live frames alike");
    }
    rig.faults().frozen_camera = true;
    let frozen: Vec<_> = (0..5).map(|_| grab()).collect();
    assert!(frozen.iter().all(|f| f.fingerprint() == live[19]));
    assert!(frozen.windows(2).all(|p| p[1].index == p[0].index + 1));
    rig.faults().frozen_camera = false;
    assert_ne!(grab().fingerprint(), live[19], "live again");

    // Geometry-only frames: the simulated detection is what they show.
    let mut geometry = rig.geometry_camera(&config);
    let a = geometry.grab().ok().flatten().and_then(|f| f.fingerprint());
    assert!(a.is_some());
    rig.faults().frozen_camera = true;
    let b = geometry.grab().ok().flatten().and_then(|f| f.fingerprint());
    assert_eq!(a, b);
}

/// A photograph for `camera.tissue_photo`: blue-dominant, where the
/// procedural tissue is red-dominant, with a ramp so it is not flat.
fn blue_photograph(dir: &std::path::Path) -> String {
    use opencv::core::{CV_8UC3, Mat, Scalar, Vector};
    let mut image = Mat::new_rows_cols_with_default(300, 400, CV_8UC3, Scalar::all(0.0))
        .unwrap_or_else(|e| panic!("{e}"));
    let bytes = image.data_bytes_mut().unwrap_or_else(|e| panic!("{e}"));
    for (i, px) in bytes.chunks_exact_mut(3).enumerate() {
        let ramp = ((i % 400) / 8) as u8;
        px.copy_from_slice(&[150 + ramp, 70, 40]);
    }
    let path = dir.join("blue.png");
    let written =
        opencv::imgcodecs::imwrite(&path, &image, &Vector::new()).unwrap_or_else(|e| panic!("{e}"));
    assert!(written);
    path.to_string_lossy().into_owned()
}

/// Mean (B, G, R) of a frame's rows 0..100 and columns 0..100, away from
/// the spot at the default start. The vignette darkens that corner to about
/// half, so callers compare channels by ratio, not by difference.
fn corner_colour(image: &opencv::core::Mat) -> [f64; 3] {
    let bytes = image.data_bytes().unwrap_or_else(|e| panic!("{e}"));
    let width = image.cols() as usize;
    let mut sum = [0.0; 3];
    for y in 0..100 {
        for x in 0..100 {
            for (c, s) in sum.iter_mut().enumerate() {
                *s += f64::from(bytes[(y * width + x) * 3 + c]);
            }
        }
    }
    sum.map(|s| s / 10_000.0)
}

/// `camera.tissue_photo`: the mock camera draws the photograph as the
/// tissue, and the spot, where it is and its truth stay the plant's.
#[test]
fn a_camera_on_a_photograph_draws_it_as_the_tissue_under_the_same_spot() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let procedural = Config::default();
    let mut on_photo = Config::default();
    on_photo.camera.tissue_photo = blue_photograph(dir.path());
    let grab = |config: &Config| {
        let rig = MockRig::new(config);
        let mut camera = rig
            .camera(config, RenderStyle::default())
            .unwrap_or_else(|e| panic!("{e}"));
        camera
            .grab()
            .ok()
            .flatten()
            .unwrap_or_else(|| panic!("no frame"))
    };
    let (tissue, photo) = (grab(&procedural), grab(&on_photo));
    let [b, _, r] = corner_colour(&tissue.image);
    assert!(
        r > 1.3 * b,
        "procedural tissue is red-dominant: B {b:.0} R {r:.0}"
    );
    let [b, _, r] = corner_colour(&photo.image);
    assert!(b > 2.0 * r, "the photograph is drawn: B {b:.0} R {r:.0}");
    assert_eq!(
        tissue.truth, photo.truth,
        "the spot is the plant's either way"
    );
    let truth = photo.truth.unwrap_or_else(|| panic!("no truth"));
    let bytes = photo.image.data_bytes().unwrap_or_else(|e| panic!("{e}"));
    let at = (truth.v.round() as usize * 720 + truth.u.round() as usize) * 3;
    assert!(
        bytes[at + 2] > 240,
        "the spot's core is drawn over the photo"
    );
}

#[test]
fn a_tissue_photo_that_cannot_be_read_is_one_line_naming_the_key() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let not_an_image = dir.path().join("notes.jpg");
    std::fs::write(&not_an_image, "not a photograph").unwrap_or_else(|e| panic!("{e}"));
    for path in [dir.path().join("missing.jpg"), not_an_image] {
        let mut config = Config::default();
        config.camera.tissue_photo = path.to_string_lossy().into_owned();
        let rig = MockRig::new(&config);
        let e = rig
            .camera(&config, RenderStyle::default())
            .err()
            .unwrap_or_default();
        assert!(
            e.starts_with(&format!("camera.tissue_photo: {}: ", path.display())),
            "{e}"
        );
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}
