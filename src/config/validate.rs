//! Semantic checks on a parsed config: ranges, units and consistency.
//!
//! Each failure is `(dotted key, reason)`; the loader adds path and line.

use super::{Config, MotorDriver, ObstacleConfig};

type Check = Result<(), (String, String)>;

fn fail(key: &str, reason: impl Into<String>) -> Check {
    Err((key.to_string(), reason.into()))
}

fn positive(key: &str, v: f64) -> Check {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        fail(key, format!("must be a positive number, got {v}"))
    }
}

fn non_negative(key: &str, v: f64) -> Check {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        fail(key, format!("must be >= 0, got {v}"))
    }
}

fn finite(key: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        fail(key, format!("must be a finite number, got {v}"))
    }
}

fn within(key: &str, v: f64, lo: f64, hi: f64) -> Check {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        fail(key, format!("must be between {lo} and {hi}, got {v}"))
    }
}

/// Runs every check, returning the first failure.
pub fn validate(c: &Config) -> Check {
    camera(c)?;
    plant(c)?;
    motors(c)?;
    detector(c)?;
    servo(c)?;
    safety(c)?;
    console(c)
}

fn camera(c: &Config) -> Check {
    let cam = &c.camera;
    if !(16..=8192).contains(&cam.width) {
        return fail(
            "camera.width",
            format!("must be between 16 and 8192 pixels, got {}", cam.width),
        );
    }
    if !(16..=8192).contains(&cam.height) {
        return fail(
            "camera.height",
            format!("must be between 16 and 8192 pixels, got {}", cam.height),
        );
    }
    positive("camera.fx", cam.fx)?;
    positive("camera.fy", cam.fy)?;
    within("camera.cx", cam.cx, 0.0, f64::from(cam.width))?;
    within("camera.cy", cam.cy, 0.0, f64::from(cam.height))?;
    within("camera.fps", cam.fps, 0.1, 1000.0)
}

fn plant(c: &Config) -> Check {
    let p = &c.plant;
    non_negative("plant.outer_curvature_per_mm", p.outer_curvature_per_mm)?;
    non_negative("plant.inner_curvature_per_mm", p.inner_curvature_per_mm)?;
    positive("plant.start_s1_mm", p.start_s1_mm)?;
    non_negative("plant.start_s2_mm", p.start_s2_mm)?;
    finite("plant.start_theta2_rad", p.start_theta2_rad)?;
    for v in p.marker_mm {
        finite("plant.marker_mm", v)?;
    }
    positive("plant.spot_diameter_mm", p.spot_diameter_mm)?;
    non_negative("plant.noise_px", p.noise_px)?;
    for v in p.backlash_rad {
        non_negative("plant.backlash_rad", v)?;
    }
    for v in p.deadband_rad {
        non_negative("plant.deadband_rad", v)?;
    }
    for v in p.target_motion.amplitude_mm {
        finite("plant.target_motion.amplitude_mm", v)?;
    }
    non_negative(
        "plant.target_motion.frequency_hz",
        p.target_motion.frequency_hz,
    )?;
    for o in &p.obstacles {
        match o {
            ObstacleConfig::Channel {
                length_mm,
                width_mm,
                height_mm,
                entry_z_mm,
                center_xy_mm,
            } => {
                positive("plant.obstacles.length_mm", *length_mm)?;
                positive("plant.obstacles.width_mm", *width_mm)?;
                positive("plant.obstacles.height_mm", *height_mm)?;
                finite("plant.obstacles.entry_z_mm", *entry_z_mm)?;
                for v in center_xy_mm {
                    finite("plant.obstacles.center_xy_mm", *v)?;
                }
            }
            ObstacleConfig::Block { min_mm, max_mm } => {
                if (0..3).any(|i| {
                    !(min_mm[i].is_finite() && max_mm[i].is_finite() && min_mm[i] < max_mm[i])
                }) {
                    return fail("plant.obstacles.max_mm", "every max_mm must exceed min_mm");
                }
            }
        }
    }
    Ok(())
}

fn motors(c: &Config) -> Check {
    let m = &c.motors;
    for v in m.lead_mm_per_rev {
        positive("motors.lead_mm_per_rev", v)?;
    }
    positive("motors.rotation_gear_ratio", m.rotation_gear_ratio)?;
    positive("motors.step_duration_s", m.step_duration_s)?;
    for v in m.max_step_rad {
        positive("motors.max_step_rad", v)?;
    }
    for i in 0..3 {
        finite("motors.q_min", m.q_min[i])?;
        finite("motors.q_max", m.q_max[i])?;
        if m.q_min[i] >= m.q_max[i] {
            return fail(
                "motors.q_max",
                format!(
                    "q{} upper limit {} must exceed lower limit {}",
                    i + 1,
                    m.q_max[i],
                    m.q_min[i]
                ),
            );
        }
        if !(m.q_min[i]..=m.q_max[i]).contains(&m.joint_at_zero[i]) {
            return fail(
                "motors.joint_at_zero",
                format!(
                    "q{} = {} lies outside its limits {}..{}",
                    i + 1,
                    m.joint_at_zero[i],
                    m.q_min[i],
                    m.q_max[i]
                ),
            );
        }
    }
    if m.q_min[1] < 0.0 {
        return fail(
            "motors.q_min",
            "q2 (inner tube extension) cannot go below 0 mm",
        );
    }
    grbl(&m.grbl)?;
    match m.driver {
        MotorDriver::Grbl => {
            if m.port.trim().is_empty() {
                return fail(
                    "motors.port",
                    "the grbl driver needs a serial port, e.g. \"/dev/ttyUSB0\"",
                );
            }
            if m.baud == 0 {
                return fail("motors.baud", "must be a positive baud rate such as 115200");
            }
            let period_ms = 1000.0 / m.grbl.poll_hz;
            if (c.safety.link_timeout_ms as f64) < 3.0 * period_ms {
                return fail(
                    "safety.link_timeout_ms",
                    format!(
                        "must be at least 3 grbl poll periods ({:.0} ms at motors.grbl.poll_hz = {}) so one late status does not trip it",
                        3.0 * period_ms,
                        m.grbl.poll_hz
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
                return fail(
                    "motors.joint_at_zero",
                    "the mock driver starts the plant at motor zero, so this must equal the plant start (start_s1_mm, start_s2_mm, start_theta2_rad in degrees)",
                );
            }
        }
    }
    Ok(())
}

fn grbl(g: &super::GrblConfig) -> Check {
    within("motors.grbl.z_units_per_rad", g.z_units_per_rad, 1e-3, 1e6)?;
    for v in g.steps_per_unit {
        positive("motors.grbl.steps_per_unit", v)?;
    }
    for v in g.max_rate_per_min {
        positive("motors.grbl.max_rate_per_min", v)?;
    }
    within("motors.grbl.poll_hz", g.poll_hz, 1.0, 100.0)?;
    let ms = |key: &str, v: u64, lo: u64, hi: u64| {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            fail(key, format!("must be between {lo} and {hi} ms, got {v}"))
        }
    };
    ms(
        "motors.grbl.banner_timeout_ms",
        g.banner_timeout_ms,
        100,
        60_000,
    )?;
    ms(
        "motors.grbl.reply_timeout_ms",
        g.reply_timeout_ms,
        10,
        60_000,
    )?;
    ms("motors.grbl.stop_confirm_ms", g.stop_confirm_ms, 10, 10_000)?;
    ms(
        "motors.grbl.write_timeout_ms",
        g.write_timeout_ms,
        1,
        10_000,
    )?;
    if g.max_garbage_lines == 0 {
        return fail("motors.grbl.max_garbage_lines", "must be at least 1");
    }
    Ok(())
}

fn detector(c: &Config) -> Check {
    let d = &c.detector;
    non_negative("detector.lambda", d.lambda)?;
    non_negative("detector.mu", d.mu)?;
    if d.lambda + d.mu <= 0.0 || d.lambda + d.mu > 1.0 + 1e-9 {
        return fail("detector.mu", "lambda + mu must be in (0, 1]");
    }
    within(
        "detector.gradient_threshold",
        d.gradient_threshold,
        0.0,
        255.0,
    )?;
    within(
        "detector.intensity_threshold",
        d.intensity_threshold,
        0.0,
        255.0,
    )?;
    if d.morph_kernel_px == 0 || d.morph_kernel_px.is_multiple_of(2) || d.morph_kernel_px > 31 {
        return fail(
            "detector.morph_kernel_px",
            format!("must be odd, 1..31, got {}", d.morph_kernel_px),
        );
    }
    non_negative("detector.min_area_px", d.min_area_px)?;
    if !(8..=1024).contains(&d.track_window_px) {
        return fail(
            "detector.track_window_px",
            format!("must be between 8 and 1024, got {}", d.track_window_px),
        );
    }
    within("detector.marker_red_min", d.marker_red_min, 0.0, 255.0)?;
    within(
        "detector.marker_red_excess",
        d.marker_red_excess,
        0.0,
        255.0,
    )?;
    within("detector.halo_min_fraction", d.halo_min_fraction, 0.0, 1.0)?;
    within(
        "detector.saliency_threshold",
        d.saliency_threshold,
        0.0,
        1.0,
    )?;
    if !(1..=8).contains(&d.saliency_downsample) {
        return fail(
            "detector.saliency_downsample",
            format!("must be between 1 and 8, got {}", d.saliency_downsample),
        );
    }
    if !(4..=64).contains(&d.superpixel_size_px) {
        return fail(
            "detector.superpixel_size_px",
            format!("must be between 4 and 64, got {}", d.superpixel_size_px),
        );
    }
    Ok(())
}

fn servo(c: &Config) -> Check {
    let s = &c.servo;
    positive("servo.eta_px", s.eta_px)?;
    within("servo.kappa_min", s.kappa_min, 0.0, 2.0)?;
    within("servo.kappa_max", s.kappa_max, s.kappa_min, 2.0)?;
    within("servo.kappa", s.kappa, s.kappa_min, s.kappa_max)?;
    non_negative("servo.gamma", s.gamma)?;
    non_negative("servo.cond_rise_threshold", s.cond_rise_threshold)?;
    if !(1..=10_000).contains(&s.pso_particles) {
        return fail("servo.pso_particles", "must be between 1 and 10000");
    }
    if !(1..=10_000).contains(&s.pso_max_iterations) {
        return fail("servo.pso_max_iterations", "must be between 1 and 10000");
    }
    finite("servo.pso_inertia", s.pso_inertia)?;
    non_negative("servo.pso_c1", s.pso_c1)?;
    non_negative("servo.pso_c2", s.pso_c2)?;
    non_negative("servo.pso_tolerance", s.pso_tolerance)?;
    if s.pso_stall_iterations == 0 {
        return fail("servo.pso_stall_iterations", "must be at least 1");
    }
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
    positive("servo.target_radius_px", s.target_radius_px)?;
    for v in s.init_step_rad {
        positive("servo.init_step_rad", v)?;
    }
    for i in 0..3 {
        if s.init_step_rad[i] > c.motors.max_step_rad[i] {
            return fail(
                "servo.init_step_rad",
                format!(
                    "q{} increment {} exceeds motors.max_step_rad {}",
                    i + 1,
                    s.init_step_rad[i],
                    c.motors.max_step_rad[i]
                ),
            );
        }
    }
    non_negative("servo.min_dq_rad", s.min_dq_rad)?;
    non_negative("servo.noise_floor_px", s.noise_floor_px)?;
    if s.max_steps == 0 {
        return fail("servo.max_steps", "must be at least 1");
    }
    Ok(())
}

fn safety(c: &Config) -> Check {
    let s = &c.safety;
    if s.marker_lost_frames == 0 {
        return fail("safety.marker_lost_frames", "must be at least 1");
    }
    if s.heartbeat_timeout_ms < 50 {
        return fail("safety.heartbeat_timeout_ms", "must be at least 50 ms");
    }
    if s.link_timeout_ms < 10 {
        return fail("safety.link_timeout_ms", "must be at least 10 ms");
    }
    if !(s.cond_hard_limit.is_finite() && s.cond_hard_limit > 1.0) {
        return fail("safety.cond_hard_limit", "must be a number above 1");
    }
    Ok(())
}

fn console(c: &Config) -> Check {
    let k = &c.console;
    // Over SSH more than 15 redraws a second only costs bandwidth.
    within("console.redraw_hz", k.redraw_hz, 1.0, 15.0)?;
    for i in 0..3 {
        positive("console.jog_fine_rad", k.jog_fine_rad[i])?;
        positive("console.jog_coarse_rad", k.jog_coarse_rad[i])?;
        if k.jog_fine_rad[i] > c.motors.max_step_rad[i]
            || k.jog_coarse_rad[i] > c.motors.max_step_rad[i]
        {
            return fail(
                "console.jog_coarse_rad",
                format!(
                    "jog steps must not exceed motors.max_step_rad ({:?})",
                    c.motors.max_step_rad
                ),
            );
        }
    }
    positive("console.target_step_px", k.target_step_px)
}
