//! Semantic checks on a parsed config: ranges, units and consistency.
//!
//! Every number has a closed range that is physically meaningful for a
//! bench CTR (not merely finite): a value that passes here must not panic
//! or hang any command. The static ranges are the table [`RANGES`], each
//! with the reason where it is not obvious; the checks that relate keys to
//! each other (limits, the image size, max step) follow it.
//!
//! Each failure is `(dotted key, reason)`; the loader adds path and line.

use super::{CameraSource, Config, MotorDriver, ObstacleConfig};

type Check = Result<(), (String, String)>;

fn fail(key: &str, reason: impl Into<String>) -> Check {
    Err((key.to_string(), reason.into()))
}

/// A number as an operator writes it: `1e308`, not 309 digits; `0.25`, not
/// `2.5e-1`.
pub fn show(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !a.is_finite() || (1e-4..1e9).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A range bound, to 5 significant digits: `6.2832` for one turn, not
/// `6.283185307179586`.
fn show_bound(v: f64) -> String {
    show(format!("{v:.4e}").parse().unwrap_or(v))
}

/// Three joint values as a TOML array, each to 5 significant digits.
fn show_joints(q: [f64; 3]) -> String {
    let parts: Vec<String> = q.iter().map(|v| show_bound(*v)).collect();
    format!("[{}]", parts.join(", "))
}

/// `v` must lie in `lo..=hi`; NaN never does.
fn within(key: &str, v: f64, lo: f64, hi: f64) -> Check {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        fail(
            key,
            format!(
                "must be between {} and {}, got {}",
                show_bound(lo),
                show_bound(hi),
                show(v)
            ),
        )
    }
}

/// The closed range of a config number, and why it ends where it does.
struct Range {
    key: &'static str,
    lo: f64,
    hi: f64,
    /// The physical reason, shown after the range; empty when obvious.
    why: &'static str,
    /// The value (or every element of an array) the range applies to.
    get: fn(&Config) -> Vec<f64>,
}

impl Range {
    fn check(&self, c: &Config) -> Check {
        let values = (self.get)(c);
        let array = values.len() > 1;
        for (i, v) in values.into_iter().enumerate() {
            if (self.lo..=self.hi).contains(&v) {
                continue;
            }
            let element = if array {
                format!("element {} ", i + 1)
            } else {
                String::new()
            };
            let why = if self.why.is_empty() {
                String::new()
            } else {
                format!(" ({})", self.why)
            };
            return fail(
                self.key,
                format!(
                    "{element}must be between {} and {}, got {}{why}",
                    show_bound(self.lo),
                    show_bound(self.hi),
                    show(v)
                ),
            );
        }
        Ok(())
    }
}

/// One turn of a motor, radians: no sane transmission has more play than
/// that, and no control step should ask for more.
const TURN: f64 = std::f64::consts::TAU;

/// Reach of a bench CTR and its world, mm: tube lengths, the marker and
/// obstacles all lie within a metre of the base.
const REACH_MM: f64 = 1000.0;

/// The static ranges, in file order. Integers are compared as f64 (exact for
/// every value in these ranges). One line per key reads best as a table.
#[rustfmt::skip]
const RANGES: &[Range] = &[
    // [camera]
    Range { key: "camera.width", lo: 16.0, hi: 8192.0, why: "pixels", get: |c| vec![f64::from(c.camera.width)] },
    Range { key: "camera.height", lo: 16.0, hi: 8192.0, why: "pixels", get: |c| vec![f64::from(c.camera.height)] },
    Range { key: "camera.fx", lo: 1.0, hi: 1e5, why: "focal length in pixels; 1e5 is a telescope", get: |c| vec![c.camera.fx] },
    Range { key: "camera.fy", lo: 1.0, hi: 1e5, why: "focal length in pixels; 1e5 is a telescope", get: |c| vec![c.camera.fy] },
    Range { key: "camera.fps", lo: 0.1, hi: 1000.0, why: "frames per second", get: |c| vec![c.camera.fps] },
    Range { key: "camera.settle_frames", lo: 0.0, hi: 30.0, why: "frames; 30 is a second at 30 fps", get: |c| vec![f64::from(c.camera.settle_frames)] },
    // [plant]
    Range { key: "plant.outer_curvature_per_mm", lo: 0.0, hi: 1.0, why: "1/mm; a bend radius under 1 mm would break a nitinol tube", get: |c| vec![c.plant.outer_curvature_per_mm] },
    Range { key: "plant.inner_curvature_per_mm", lo: 0.0, hi: 1.0, why: "1/mm; a bend radius under 1 mm would break a nitinol tube", get: |c| vec![c.plant.inner_curvature_per_mm] },
    Range { key: "plant.start_s1_mm", lo: 0.1, hi: REACH_MM, why: "mm", get: |c| vec![c.plant.start_s1_mm] },
    Range { key: "plant.start_s2_mm", lo: 0.0, hi: REACH_MM, why: "mm", get: |c| vec![c.plant.start_s2_mm] },
    Range { key: "plant.start_theta2_rad", lo: -10.0 * TURN, hi: 10.0 * TURN, why: "rad; ten turns either way", get: |c| vec![c.plant.start_theta2_rad] },
    Range { key: "plant.marker_mm", lo: -REACH_MM, hi: REACH_MM, why: "mm from the base", get: |c| c.plant.marker_mm.to_vec() },
    Range { key: "plant.spot_diameter_mm", lo: 0.01, hi: 50.0, why: "mm", get: |c| vec![c.plant.spot_diameter_mm] },
    Range { key: "plant.noise_px", lo: 0.0, hi: 100.0, why: "pixels; more noise than that is no detection at all", get: |c| vec![c.plant.noise_px] },
    Range { key: "plant.backlash_rad", lo: 0.0, hi: TURN, why: "motor rad; more play than one turn is a broken transmission", get: |c| c.plant.backlash_rad.to_vec() },
    Range { key: "plant.deadband_rad", lo: 0.0, hi: TURN, why: "motor rad; more than one turn and the motor never moves", get: |c| c.plant.deadband_rad.to_vec() },
    Range { key: "plant.target_motion.amplitude_mm", lo: -100.0, hi: 100.0, why: "mm; respiration moves tissue by tens of mm", get: |c| c.plant.target_motion.amplitude_mm.to_vec() },
    Range { key: "plant.contact.breakaway", lo: 0.0, hi: 100.0, why: "mm, mm, rad of drive motion stored before a stuck tube slips; 0 = no sticking", get: |c| c.plant.contact.breakaway.to_vec() },
    Range { key: "plant.target_motion.frequency_hz", lo: 0.0, hi: 10.0, why: "Hz; breathing and heartbeat are below 3 Hz", get: |c| vec![c.plant.target_motion.frequency_hz] },
    // [motors]
    Range { key: "motors.baud", lo: 1200.0, hi: 4_000_000.0, why: "serial baud rate, e.g. 115200", get: |c| vec![f64::from(c.motors.baud)] },
    Range { key: "motors.lead_mm_per_rev", lo: 0.1, hi: 100.0, why: "mm per motor revolution of a lead screw or belt", get: |c| c.motors.lead_mm_per_rev.to_vec() },
    Range { key: "motors.rotation_gear_ratio", lo: 0.01, hi: 100.0, why: "motor rad per tube rad", get: |c| vec![c.motors.rotation_gear_ratio] },
    Range { key: "motors.max_step_rad", lo: 1e-4, hi: TURN, why: "motor rad; at most one motor turn per control step", get: |c| c.motors.max_step_rad.to_vec() },
    Range { key: "motors.step_duration_s", lo: 0.001, hi: 10.0, why: "seconds per control step", get: |c| vec![c.motors.step_duration_s] },
    // [motors.grbl]
    Range { key: "motors.grbl.z_units_per_rad", lo: 1e-3, hi: 1e6, why: "1 = radians, 57.29578 = degrees", get: |c| vec![c.motors.grbl.z_units_per_rad] },
    Range { key: "motors.grbl.steps_per_unit", lo: 0.1, hi: 1e5, why: "steps per mm or per Z unit, as GRBL's $100..$102", get: |c| c.motors.grbl.steps_per_unit.to_vec() },
    Range { key: "motors.grbl.max_rate_per_min", lo: 0.1, hi: 1e5, why: "units/min, as GRBL's $110..$112", get: |c| c.motors.grbl.max_rate_per_min.to_vec() },
    Range { key: "motors.grbl.poll_hz", lo: 1.0, hi: 100.0, why: "status queries per second", get: |c| vec![c.motors.grbl.poll_hz] },
    Range { key: "motors.grbl.banner_timeout_ms", lo: 100.0, hi: 60_000.0, why: "ms", get: |c| vec![c.motors.grbl.banner_timeout_ms as f64] },
    Range { key: "motors.grbl.reply_timeout_ms", lo: 10.0, hi: 60_000.0, why: "ms", get: |c| vec![c.motors.grbl.reply_timeout_ms as f64] },
    Range { key: "motors.grbl.stop_confirm_ms", lo: 10.0, hi: 10_000.0, why: "ms", get: |c| vec![c.motors.grbl.stop_confirm_ms as f64] },
    Range { key: "motors.grbl.write_timeout_ms", lo: 1.0, hi: 10_000.0, why: "ms", get: |c| vec![c.motors.grbl.write_timeout_ms as f64] },
    Range { key: "motors.grbl.max_garbage_lines", lo: 1.0, hi: 1000.0, why: "lines", get: |c| vec![f64::from(c.motors.grbl.max_garbage_lines)] },
    // [detector]
    Range { key: "detector.lambda", lo: 0.0, hi: 1.0, why: "", get: |c| vec![c.detector.lambda] },
    Range { key: "detector.mu", lo: 0.0, hi: 1.0, why: "", get: |c| vec![c.detector.mu] },
    Range { key: "detector.gradient_threshold", lo: 0.0, hi: 255.0, why: "grey level", get: |c| vec![c.detector.gradient_threshold] },
    Range { key: "detector.intensity_threshold", lo: 0.0, hi: 255.0, why: "grey level", get: |c| vec![c.detector.intensity_threshold] },
    Range { key: "detector.min_area_px", lo: 0.0, hi: 1e6, why: "pixels", get: |c| vec![c.detector.min_area_px] },
    Range { key: "detector.track_window_px", lo: 8.0, hi: 1024.0, why: "pixels", get: |c| vec![f64::from(c.detector.track_window_px)] },
    Range { key: "detector.spot_contrast", lo: 1.0, hi: 255.0, why: "levels of P above the tissue", get: |c| vec![c.detector.spot_contrast] },
    Range { key: "detector.halo_red_gain", lo: 0.0, hi: 1.0, why: "fraction of the tissue's redness", get: |c| vec![c.detector.halo_red_gain] },
    Range { key: "detector.halo_red_dominance", lo: 0.0, hi: 1.0, why: "fraction of the red gain", get: |c| vec![c.detector.halo_red_dominance] },
    Range { key: "detector.abstain_log_odds", lo: 0.0, hi: 20.0, why: "a difference of log-odds", get: |c| vec![c.detector.abstain_log_odds] },
    Range { key: "detector.spot_score_min", lo: 0.0, hi: 1.0, why: "a probability", get: |c| vec![c.detector.spot_score_min] },
    Range { key: "detector.track_score_min", lo: 0.0, hi: 1.0, why: "a probability", get: |c| vec![c.detector.track_score_min] },
    Range { key: "detector.saliency_threshold", lo: 0.0, hi: 1.0, why: "", get: |c| vec![c.detector.saliency_threshold] },
    Range { key: "detector.saliency_downsample", lo: 1.0, hi: 8.0, why: "", get: |c| vec![f64::from(c.detector.saliency_downsample)] },
    Range { key: "detector.superpixel_size_px", lo: 4.0, hi: 64.0, why: "", get: |c| vec![f64::from(c.detector.superpixel_size_px)] },
    // [servo]
    Range { key: "servo.eta_px", lo: 0.01, hi: 1000.0, why: "pixels per step", get: |c| vec![c.servo.eta_px] },
    Range { key: "servo.kappa_min", lo: 0.0, hi: 2.0, why: "Broyden rates above 2 diverge", get: |c| vec![c.servo.kappa_min] },
    Range { key: "servo.gamma", lo: 0.0, hi: 100.0, why: "", get: |c| vec![c.servo.gamma] },
    Range { key: "servo.cond_rise_threshold", lo: 0.0, hi: 1000.0, why: "a fraction of cond(J)", get: |c| vec![c.servo.cond_rise_threshold] },
    Range { key: "servo.pso_particles", lo: 1.0, hi: 1000.0, why: "each control step must finish within a few frames", get: |c| vec![c.servo.pso_particles as f64] },
    Range { key: "servo.pso_max_iterations", lo: 1.0, hi: 1000.0, why: "each control step must finish within a few frames", get: |c| vec![c.servo.pso_max_iterations as f64] },
    Range { key: "servo.pso_inertia", lo: 0.0, hi: 1.0, why: "an inertia of 1 or more never converges", get: |c| vec![c.servo.pso_inertia] },
    Range { key: "servo.pso_c1", lo: 0.0, hi: 4.0, why: "PSO accelerations above 4 diverge", get: |c| vec![c.servo.pso_c1] },
    Range { key: "servo.pso_c2", lo: 0.0, hi: 4.0, why: "PSO accelerations above 4 diverge", get: |c| vec![c.servo.pso_c2] },
    Range { key: "servo.pso_tolerance", lo: 0.0, hi: 1.0, why: "", get: |c| vec![c.servo.pso_tolerance] },
    Range { key: "servo.pso_stall_iterations", lo: 1.0, hi: 1000.0, why: "", get: |c| vec![c.servo.pso_stall_iterations as f64] },
    Range { key: "servo.target_radius_px", lo: 0.1, hi: 1000.0, why: "pixels", get: |c| vec![c.servo.target_radius_px] },
    Range { key: "servo.init_step_rad", lo: 1e-6, hi: TURN, why: "motor rad", get: |c| c.servo.init_step_rad.to_vec() },
    Range { key: "servo.init_missed_frames", lo: 0.0, hi: 100.0, why: "frames; 100 is over 3 s per pose at 30 fps", get: |c| vec![c.servo.init_missed_frames as f64] },
    Range { key: "servo.init_frames_per_pose", lo: 1.0, hi: 100.0, why: "frames; 100 is over 3 s per pose at 30 fps", get: |c| vec![c.servo.init_frames_per_pose as f64] },
    Range { key: "servo.min_dq_rad", lo: 0.0, hi: 1.0, why: "motor rad", get: |c| vec![c.servo.min_dq_rad] },
    Range { key: "servo.noise_floor_px", lo: 0.0, hi: 100.0, why: "pixels", get: |c| vec![c.servo.noise_floor_px] },
    Range { key: "servo.max_steps", lo: 1.0, hi: 100_000.0, why: "control steps", get: |c| vec![c.servo.max_steps as f64] },
    Range { key: "servo.joint_scale_rad", lo: 0.0, hi: TURN, why: "motor rad per scaled unit; 0 = init_step_rad", get: |c| c.servo.joint_scale_rad.to_vec() },
    Range { key: "servo.robust_initial_sd", lo: 1e-3, hi: 10.0, why: "a fraction of J0's rms entry", get: |c| vec![c.servo.robust_initial_sd] },
    Range { key: "servo.robust_drift", lo: 0.0, hi: 1.0, why: "a fraction of J0's rms entry per step", get: |c| vec![c.servo.robust_drift] },
    Range { key: "servo.robust_noise_alpha", lo: 1e-3, hi: 1.0, why: "a smoothing factor", get: |c| vec![c.servo.robust_noise_alpha] },
    // [safety]
    Range { key: "safety.marker_lost_frames", lo: 1.0, hi: 1000.0, why: "frames; 1000 is half a minute at 30 fps", get: |c| vec![f64::from(c.safety.marker_lost_frames)] },
    Range { key: "safety.frozen_camera_moves", lo: 1.0, hi: 100.0, why: "moves; each is at most one max step of blind motion", get: |c| vec![f64::from(c.safety.frozen_camera_moves)] },
    Range { key: "safety.heartbeat_timeout_ms", lo: 50.0, hi: 60_000.0, why: "ms", get: |c| vec![c.safety.heartbeat_timeout_ms as f64] },
    Range { key: "safety.link_timeout_ms", lo: 10.0, hi: 60_000.0, why: "ms", get: |c| vec![c.safety.link_timeout_ms as f64] },
    Range { key: "safety.cond_hard_limit", lo: 1.01, hi: 1e12, why: "cond(J) is at least 1", get: |c| vec![c.safety.cond_hard_limit] },
    // [console]
    Range { key: "console.redraw_hz", lo: 1.0, hi: 15.0, why: "over SSH more than 15 redraws a second only costs bandwidth", get: |c| vec![c.console.redraw_hz] },
    Range { key: "console.jog_fine_rad", lo: 1e-6, hi: TURN, why: "motor rad", get: |c| c.console.jog_fine_rad.to_vec() },
    Range { key: "console.jog_coarse_rad", lo: 1e-6, hi: TURN, why: "motor rad", get: |c| c.console.jog_coarse_rad.to_vec() },
    Range { key: "console.target_step_px", lo: 0.1, hi: 1000.0, why: "pixels", get: |c| vec![c.console.target_step_px] },
    // [study]
    Range { key: "study.confined.center_xy_mm", lo: -REACH_MM, hi: REACH_MM, why: "mm from the base", get: |c| c.study.confined.center_xy_mm.to_vec() },
    Range { key: "study.confined.entry_z_mm", lo: -REACH_MM, hi: REACH_MM, why: "mm from the base", get: |c| vec![c.study.confined.entry_z_mm] },
    Range { key: "study.confined.length_mm", lo: 0.1, hi: REACH_MM, why: "mm", get: |c| vec![c.study.confined.length_mm] },
    Range { key: "study.confined.width_mm", lo: 0.1, hi: REACH_MM, why: "mm", get: |c| vec![c.study.confined.width_mm] },
    Range { key: "study.confined.height_mm", lo: 0.1, hi: REACH_MM, why: "mm", get: |c| vec![c.study.confined.height_mm] },
    Range { key: "study.confined.contact.breakaway", lo: 0.0, hi: 100.0, why: "mm, mm, rad of drive motion stored before a stuck tube slips", get: |c| c.study.confined.contact.breakaway.to_vec() },
    Range { key: "study.confined.backlash_rad", lo: 0.0, hi: TURN, why: "motor rad; more play than one turn is a broken transmission", get: |c| c.study.confined.backlash_rad.to_vec() },
    Range { key: "study.confined.start_jitter", lo: 0.0, hi: 100.0, why: "mm, mm, rad", get: |c| c.study.confined.start_jitter.to_vec() },
    Range { key: "study.confined.marker_jitter_mm", lo: 0.0, hi: 100.0, why: "mm", get: |c| vec![c.study.confined.marker_jitter_mm] },
    Range { key: "study.confined.noise_px", lo: 0.0, hi: 100.0, why: "pixels; more noise than that is no detection at all", get: |c| vec![c.study.confined.noise_px] },
    Range { key: "study.confined.max_draws", lo: 1.0, hi: 10_000.0, why: "draws per run; each runs a feasibility search", get: |c| vec![c.study.confined.max_draws as f64] },
    Range { key: "study.noise.levels_px", lo: 0.0, hi: 100.0, why: "pixels; more noise than that is no detection at all", get: |c| c.study.noise.levels_px.clone() },
    Range { key: "study.singular3.inner_extension_mm", lo: 0.0, hi: REACH_MM, why: "mm of inner tube out of the outer tube", get: |c| vec![c.study.singular3.inner_extension_mm] },
    Range { key: "study.singular3.depth_mm", lo: 1.0, hi: REACH_MM, why: "mm in front of the camera", get: |c| vec![c.study.singular3.depth_mm] },
    Range { key: "study.singular3.offset_px", lo: 0.0, hi: 1000.0, why: "pixels from the principal point", get: |c| vec![c.study.singular3.offset_px] },
    Range { key: "study.singular3.noise_px", lo: 0.0, hi: 100.0, why: "pixels", get: |c| vec![c.study.singular3.noise_px] },
];

/// Runs every check, returning the first failure.
pub fn validate(c: &Config) -> Check {
    special_forms(c)?;
    for range in RANGES {
        range.check(c)?;
    }
    camera(c)?;
    obstacles(c)?;
    joint_limits(c)?;
    motors(c)?;
    detector(c)?;
    servo(c)?;
    console(c)
}

/// Rules with a message of their own, checked before the generic ranges.
fn special_forms(c: &Config) -> Check {
    let k = c.detector.morph_kernel_px;
    if k == 0 || k.is_multiple_of(2) || k > 31 {
        return fail(
            "detector.morph_kernel_px",
            format!("must be odd, 1..31, got {k}"),
        );
    }
    if c.motors.q_min[1] < 0.0 {
        return fail(
            "motors.q_min",
            "q2 (inner tube extension) cannot go below 0 mm",
        );
    }
    Ok(())
}

fn camera(c: &Config) -> Check {
    let cam = &c.camera;
    within("camera.cx", cam.cx, 0.0, f64::from(cam.width))?;
    within("camera.cy", cam.cy, 0.0, f64::from(cam.height))?;
    // A real camera shows its own tissue: a photo set beside it would be
    // ignored without a word, and the operator would think it in use.
    if !cam.tissue_photo.is_empty() && cam.source != CameraSource::Sim {
        return fail(
            "camera.tissue_photo",
            "only the simulated camera (source = \"sim\") draws a photograph as tissue; remove it for a real camera",
        );
    }
    Ok(())
}

fn obstacles(c: &Config) -> Check {
    let reach = |key: &str, values: &[f64]| {
        values
            .iter()
            .try_for_each(|v| within(key, *v, -REACH_MM, REACH_MM))
    };
    let size = |key: &str, v: f64| within(key, v, 0.1, REACH_MM);
    for o in &c.plant.obstacles {
        match o {
            ObstacleConfig::Channel {
                length_mm,
                width_mm,
                height_mm,
                entry_z_mm,
                center_xy_mm,
            } => {
                size("plant.obstacles.length_mm", *length_mm)?;
                size("plant.obstacles.width_mm", *width_mm)?;
                size("plant.obstacles.height_mm", *height_mm)?;
                reach("plant.obstacles.entry_z_mm", &[*entry_z_mm])?;
                reach("plant.obstacles.center_xy_mm", center_xy_mm)?;
            }
            ObstacleConfig::Block { min_mm, max_mm } => {
                reach("plant.obstacles.min_mm", min_mm)?;
                reach("plant.obstacles.max_mm", max_mm)?;
                if (0..3).any(|i| min_mm[i] >= max_mm[i]) {
                    return fail("plant.obstacles.max_mm", "every max_mm must exceed min_mm");
                }
            }
        }
    }
    Ok(())
}

/// Joint limits: q1, q2 in mm within the bench's reach (q2 >= 0 is
/// checked first, with its own message); q3 in degrees, at most ten turns
/// either way (the inner tube's cabling winds up).
const JOINT_RANGE: [(f64, f64); 3] = [(0.0, REACH_MM), (0.0, REACH_MM), (-3600.0, 3600.0)];

fn joint_limits(c: &Config) -> Check {
    let m = &c.motors;
    for (i, (lo, hi)) in JOINT_RANGE.into_iter().enumerate() {
        let q = format!("q{} ", i + 1);
        for (key, v) in [("motors.q_min", m.q_min[i]), ("motors.q_max", m.q_max[i])] {
            if !(lo..=hi).contains(&v) {
                return fail(
                    key,
                    format!(
                        "{q}must be between {} and {}, got {}",
                        show_bound(lo),
                        show_bound(hi),
                        show(v)
                    ),
                );
            }
        }
        if m.q_min[i] >= m.q_max[i] {
            return fail(
                "motors.q_max",
                format!(
                    "q{} upper limit {} must exceed lower limit {}",
                    i + 1,
                    show(m.q_max[i]),
                    show(m.q_min[i])
                ),
            );
        }
        let start_keys = [
            "plant.start_s1_mm",
            "plant.start_s2_mm",
            "plant.start_theta2_rad",
        ];
        let start = c.plant.start_joint()[i];
        let start_in_limit_units = if i == 2 { start.to_degrees() } else { start };
        if m.driver == MotorDriver::Mock
            && !(m.q_min[i]..=m.q_max[i]).contains(&start_in_limit_units)
        {
            return fail(
                start_keys[i],
                format!(
                    "q{} starts at {} {}, outside its limits {}..{} (motors.q_min, motors.q_max)",
                    i + 1,
                    show_bound(start_in_limit_units),
                    if i == 2 { "degrees" } else { "mm" },
                    show(m.q_min[i]),
                    show(m.q_max[i])
                ),
            );
        }
        if !(m.q_min[i]..=m.q_max[i]).contains(&m.joint_at_zero[i]) {
            return fail(
                "motors.joint_at_zero",
                format!(
                    "q{} = {} lies outside its limits {}..{}",
                    i + 1,
                    show(m.joint_at_zero[i]),
                    show(m.q_min[i]),
                    show(m.q_max[i])
                ),
            );
        }
    }
    Ok(())
}

fn motors(c: &Config) -> Check {
    let m = &c.motors;
    match m.driver {
        MotorDriver::Grbl => {
            if m.port.trim().is_empty() {
                return fail(
                    "motors.port",
                    "the grbl driver needs a serial port, e.g. \"/dev/ttyUSB0\"",
                );
            }
            let period_ms = 1000.0 / m.grbl.poll_hz;
            if (c.safety.link_timeout_ms as f64) < 3.0 * period_ms {
                return fail(
                    "safety.link_timeout_ms",
                    format!(
                        "must be at least 3 grbl poll periods ({:.0} ms at motors.grbl.poll_hz = {}) so one late status does not trip it",
                        3.0 * period_ms,
                        show(m.grbl.poll_hz)
                    ),
                );
            }
        }
        MotorDriver::Mock => {
            let plant = c.plant.start_joint();
            let zero = [
                m.joint_at_zero[0],
                m.joint_at_zero[1],
                m.joint_at_zero[2].to_radians(),
            ];
            if (0..3).any(|i| (plant[i] - zero[i]).abs() > 1e-9) {
                let degrees = [plant[0], plant[1], plant[2].to_degrees()];
                return fail(
                    "motors.joint_at_zero",
                    format!(
                        "is {} but the plant starts at {}: the mock motors read zero at the plant start, so set it to that (q3 in degrees) or leave it out to follow [plant]",
                        show_joints(m.joint_at_zero),
                        show_joints(degrees)
                    ),
                );
            }
        }
    }
    Ok(())
}

fn detector(c: &Config) -> Check {
    let d = &c.detector;
    if d.lambda + d.mu <= 0.0 || d.lambda + d.mu > 1.0 + 1e-9 {
        return fail("detector.mu", "lambda + mu must be in (0, 1]");
    }
    if !matches!(d.field_of_view_px[..], [] | [_, _, _])
        || d.field_of_view_px
            .iter()
            .any(|v| v.is_nan() || v.abs() > 1e6)
        || d.field_of_view_px.get(2).is_some_and(|&r| r <= 0.0)
    {
        return fail(
            "detector.field_of_view_px",
            format!(
                "must be [] (the whole frame) or [cx, cy, r] in pixels, each within +-1000000 and r > 0, got {:?}",
                d.field_of_view_px
            ),
        );
    }
    Ok(())
}

fn servo(c: &Config) -> Check {
    let s = &c.servo;
    within("servo.kappa_max", s.kappa_max, s.kappa_min, 2.0)?;
    within("servo.kappa", s.kappa, s.kappa_min, s.kappa_max)?;
    within(
        "servo.target_px",
        s.target_px[0],
        0.0,
        f64::from(c.camera.width),
    )?;
    within(
        "servo.target_px",
        s.target_px[1],
        0.0,
        f64::from(c.camera.height),
    )?;
    for i in 0..3 {
        if s.init_step_rad[i] > c.motors.max_step_rad[i] {
            return fail(
                "servo.init_step_rad",
                format!(
                    "q{} increment {} exceeds motors.max_step_rad {}",
                    i + 1,
                    show(s.init_step_rad[i]),
                    show(c.motors.max_step_rad[i])
                ),
            );
        }
    }
    Ok(())
}

/// Jog steps are clamped by max_step_rad anyway; a larger one in the config
/// is a mistake worth naming (the key that is too large, not its sibling).
fn console(c: &Config) -> Check {
    let k = &c.console;
    let max = c.motors.max_step_rad;
    for (key, steps) in [
        ("console.jog_fine_rad", k.jog_fine_rad),
        ("console.jog_coarse_rad", k.jog_coarse_rad),
    ] {
        if (0..3).any(|i| steps[i] > max[i]) {
            let shown: Vec<String> = max.iter().map(|v| show(*v)).collect();
            return fail(
                key,
                format!(
                    "jog steps must not exceed motors.max_step_rad ([{}])",
                    shown.join(", ")
                ),
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_shown_compactly() {
        assert_eq!(show(1e308), "1e308");
        assert_eq!(show(-1e-7), "-1e-7");
        assert_eq!(show(0.25), "0.25");
        assert_eq!(show(0.0), "0");
        assert_eq!(show(115200.0), "115200");
        assert_eq!(show(f64::NAN), "NaN");
        assert_eq!(show_bound(std::f64::consts::TAU), "6.2832");
    }

    #[test]
    fn the_defaults_pass_every_range() {
        assert_eq!(validate(&Config::default()), Ok(()));
    }
}
