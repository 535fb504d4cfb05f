//! The configs of the three studies, built from the user's base config so
//! that every other setting (limits, gains, PSO) is the user's.

use nalgebra::Vector3;
use rand::Rng;

use crate::config::{Config, ObstacleConfig};
use crate::sim::Plant;

/// Fig. 11's channel: L = 32 mm along the insertion axis, W = 16 mm (x),
/// H = 9 mm (y).
pub const CHANNEL_LENGTH_MM: f64 = 32.0;
pub const CHANNEL_WIDTH_MM: f64 = 16.0;
pub const CHANNEL_HEIGHT_MM: f64 = 9.0;
/// Where the channel starts along z. The Table 2 start has the outer tube's
/// tip at z = 50 mm; a channel over z = 45..77 mm holds the first ~27 mm of
/// the curved inner tube (x <= 4.7 mm at the exit), which is free at the
/// start, but on the free-space path to the target q1 retracts by ~14 mm
/// and q2 extends by ~14 mm, so ~42 mm of the bend would sit inside the
/// channel and reach x = 10.8 mm, past the +x wall at 8 mm: the channel is
/// "in the way" and the tube is held by the wall near the end of the path.
pub const CHANNEL_ENTRY_Z_MM: f64 = 45.0;

/// Jitter of the confined study's start, per joint (mm, mm, rad), uniform +-.
pub const START_JITTER: [f64; 3] = [2.0, 2.0, 0.05];
/// Jitter of the marker position, mm per axis, uniform +-.
pub const MARKER_JITTER_MM: f64 = 5.0;

/// The noise study's detection noise levels, U(+-e) pixels (Figs. 6-7).
pub const NOISE_LEVELS_PX: [f64; 4] = [5.0, 10.0, 15.0, 20.0];

/// Sets the plant start and keeps the motor map consistent with it (the
/// mock motors read zero at the start).
pub fn set_start(config: &mut Config, q: [f64; 3]) {
    config.plant.start_s1_mm = q[0];
    config.plant.start_s2_mm = q[1];
    config.plant.start_theta2_rad = q[2];
    config.motors.joint_at_zero = [q[0], q[1], q[2].to_degrees()];
}

/// Noise study: the base config with detection noise U(+-noise_px).
pub fn noise_config(base: &Config, noise_px: f64, plant_seed: u64) -> Config {
    let mut c = base.clone();
    c.plant.noise_px = noise_px;
    c.plant.seed = plant_seed;
    c
}

/// The Fig. 11 channel as an obstacle config.
pub fn fig11_channel() -> ObstacleConfig {
    ObstacleConfig::Channel {
        center_xy_mm: [0.0, 0.0],
        entry_z_mm: CHANNEL_ENTRY_Z_MM,
        length_mm: CHANNEL_LENGTH_MM,
        width_mm: CHANNEL_WIDTH_MM,
        height_mm: CHANNEL_HEIGHT_MM,
    }
}

/// Confined study: the channel in the way, start and marker jittered by
/// `rng` (re-drawn until the start is free of the walls and the marker is
/// in view, at most 100 times).
pub fn confined_config<R: Rng + ?Sized>(base: &Config, plant_seed: u64, rng: &mut R) -> Config {
    let mut c = base.clone();
    c.plant.seed = plant_seed;
    c.plant.obstacles.push(fig11_channel());
    let start = base.plant.start_joint();
    let marker = base.plant.marker_mm;
    for _ in 0..100 {
        let q = [
            start[0] + rng.random_range(-START_JITTER[0]..=START_JITTER[0]),
            start[1] + rng.random_range(-START_JITTER[1]..=START_JITTER[1]),
            start[2] + rng.random_range(-START_JITTER[2]..=START_JITTER[2]),
        ];
        let m = [
            marker[0] + rng.random_range(-MARKER_JITTER_MM..=MARKER_JITTER_MM),
            marker[1] + rng.random_range(-MARKER_JITTER_MM..=MARKER_JITTER_MM),
            marker[2] + rng.random_range(-MARKER_JITTER_MM..=MARKER_JITTER_MM),
        ];
        set_start(&mut c, q);
        c.plant.marker_mm = m;
        let plant = Plant::new(&c);
        let free = !crate::sim::obstacles::collides(
            &c.plant
                .obstacles
                .iter()
                .map(crate::sim::obstacles::Obstacle::from_config)
                .collect::<Vec<_>>(),
            &plant.kinematics().backbone(&plant.joints(), 1.0),
        );
        if free && plant.view().visible {
            break;
        }
    }
    c
}

/// Singular configuration 3 (Sec. VI.B.3): the target is the principal
/// point and the marker sits almost on the start camera's optical axis, far
/// away (`depth_mm`) and `offset_px` off the principal point along the
/// image diagonal, so reaching the target asks for motion along the optical
/// axis, where the image Jacobian of the camera loses rank.
pub fn singular3_config(base: &Config, depth_mm: f64, offset_px: f64) -> Config {
    let mut c = base.clone();
    c.servo.target_px = [c.camera.cx, c.camera.cy];
    let plant = Plant::new(&c);
    let pose = plant.tip_pose();
    let off = offset_px / std::f64::consts::SQRT_2;
    let local = Vector3::new(
        off * depth_mm / c.camera.fx,
        off * depth_mm / c.camera.fy,
        depth_mm,
    );
    let world = pose.position + pose.rotation * local;
    c.plant.marker_mm = [world.x, world.y, world.z];
    c
}
