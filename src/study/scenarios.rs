//! The configs of the three studies, built from the user's base config so
//! that every other setting (limits, gains, PSO) is the user's; the
//! scenarios themselves (channel, contact, jitters, noise levels) are its
//! `[study.*]` sections.

use nalgebra::Vector3;
use rand::Rng;

use super::feasibility::reachable_inside;
use crate::config::{Config, ObstacleConfig};
use crate::sim::Plant;

/// Sets the plant start and keeps the motor map consistent with it (the
/// mock motors read zero at the start).
pub fn set_start(config: &mut Config, q: [f64; 3]) {
    config.plant.start_s1_mm = q[0];
    config.plant.start_s2_mm = q[1];
    config.plant.start_theta2_rad = q[2];
    config.zero_motors_at_plant_start();
}

/// Noise study: the base config with detection noise U(+-noise_px).
pub fn noise_config(base: &Config, noise_px: f64, plant_seed: u64) -> Config {
    let mut c = base.clone();
    c.plant.noise_px = noise_px;
    c.plant.seed = plant_seed;
    c
}

/// The `[study.confined]` channel as an obstacle config.
pub fn study_channel(base: &Config) -> ObstacleConfig {
    let c = &base.study.confined;
    ObstacleConfig::Channel {
        center_xy_mm: c.center_xy_mm,
        entry_z_mm: c.entry_z_mm,
        length_mm: c.length_mm,
        width_mm: c.width_mm,
        height_mm: c.height_mm,
    }
}

/// How a confined run's draw went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Draw {
    /// Draws rejected before the one used.
    pub redraws: usize,
    /// Whether the draw used has a target reachable with the tube inside
    /// the channel (false only when every draw failed).
    pub reachable: bool,
}

/// Confined study: `[study.confined]`'s channel, contact model, backlash
/// and noise on the base config, start and marker jittered by `rng`. A draw
/// is used when the start is inside the channel, the marker is in view and
/// [`reachable_inside`] finds a configuration inside the channel that puts
/// the marker on the target; otherwise it is redrawn (at most `max_draws`).
pub fn confined_config<R: Rng + ?Sized>(
    base: &Config,
    plant_seed: u64,
    rng: &mut R,
) -> (Config, Draw) {
    let sc = &base.study.confined;
    let mut c = base.clone();
    c.plant.seed = plant_seed;
    c.plant.obstacles.push(study_channel(base));
    c.plant.contact = sc.contact.clone();
    c.plant.backlash_rad = sc.backlash_rad;
    c.plant.noise_px = sc.noise_px;
    let start = base.plant.start_joint();
    let marker = base.plant.marker_mm;
    let mut jitter = |w: f64| {
        if w > 0.0 {
            rng.random_range(-w..=w)
        } else {
            0.0
        }
    };
    for draw in 0..sc.max_draws.max(1) {
        let q = [
            start[0] + jitter(sc.start_jitter[0]),
            start[1] + jitter(sc.start_jitter[1]),
            start[2] + jitter(sc.start_jitter[2]),
        ];
        let m = [
            marker[0] + jitter(sc.marker_jitter_mm),
            marker[1] + jitter(sc.marker_jitter_mm),
            marker[2] + jitter(sc.marker_jitter_mm),
        ];
        set_start(&mut c, q);
        c.plant.marker_mm = m;
        let plant = Plant::new(&c);
        if plant.is_free_at(&plant.joints())
            && plant.view().visible
            && reachable_inside(&c).is_some()
        {
            return (
                c,
                Draw {
                    redraws: draw,
                    reachable: true,
                },
            );
        }
    }
    (
        c,
        Draw {
            redraws: sc.max_draws.max(1),
            reachable: false,
        },
    )
}

/// Singular configuration 3 (Sec. VI.B.3): the target is the principal
/// point and the marker sits almost on the start camera's optical axis, far
/// away (`depth_mm`) and `offset_px` off the principal point along the
/// image diagonal, so reaching the target asks for motion along the optical
/// axis, where the image Jacobian of the camera loses rank. The start is
/// the configured one with the inner tube out by `inner_extension_mm`
/// (default 0, hidden: only then is q1 a translation along the optical
/// axis, as the paper's "pure backward translational endoscope motion"
/// needs; a curved tube lets the laws tilt the camera instead), and the
/// detection noise is U(+-`noise_px`).
pub fn singular3_config(base: &Config) -> Config {
    let s3 = &base.study.singular3;
    let (depth_mm, offset_px) = (s3.depth_mm, s3.offset_px);
    let mut c = base.clone();
    c.plant.noise_px = s3.noise_px;
    let start = base.plant.start_joint();
    set_start(&mut c, [start[0], s3.inner_extension_mm, start[2]]);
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
