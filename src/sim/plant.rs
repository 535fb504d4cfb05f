//! The simulated bench: a CTR driven by motors (with optional backlash and
//! deadband), a laser marker on tissue (optionally moving), obstacles, and the
//! endoscope's view of the marker.
//!
//! Controllers never touch this type: they reach it only through the
//! `Motors` and `Camera` traits of `hw::mock`.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand::distr::uniform::{UniformFloat, UniformSampler};
use rand_chacha::ChaCha8Rng;

use super::camera::Pinhole;
use super::ctr::{CtrKinematics, Pose};
use super::obstacles::Obstacle;
use crate::config::{Config, ContactModel};
use crate::units::{JointMap, JointVector};

/// Backbone sampling for contact checks, mm.
const BACKBONE_SPACING_MM: f64 = 1.0;
/// Largest joint sub-step while moving: mm for q1/q2, rad for q3.
const SUBSTEP: [f64; 3] = [0.1, 0.1, 0.002];

/// What the endoscope sees of the marker at this instant (noise-free).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerView {
    /// Projected centre, pixels; `None` when the marker is behind the camera.
    pub pixel: Option<(f64, f64)>,
    /// Depth along the optical axis, mm.
    pub depth_mm: f64,
    /// Apparent radius of the laser spot, pixels.
    pub radius_px: f64,
    /// Centre inside the image and in front of the camera.
    pub visible: bool,
}

/// The simulated CTR bench.
#[derive(Debug, Clone)]
pub struct Plant {
    kinematics: CtrKinematics,
    obstacles: Vec<Obstacle>,
    /// Backbone points closer to the base than this arc length cannot touch
    /// any obstacle (the lowest z of them all, at least 0).
    contact_from_mm: f64,
    pinhole: Pinhole,
    joint_map: JointMap,
    marker_mm: Vector3<f64>,
    motion_amplitude_mm: Vector3<f64>,
    motion_frequency_hz: f64,
    spot_radius_mm: f64,
    noise_px: f64,
    backlash_rad: JointVector,
    deadband_rad: JointVector,
    contact: ContactModel,
    breakaway: JointVector,
    /// Drive motion stored as bending of the tube while it sticks to a wall
    /// (stick-slip contact), joint units.
    stored: JointVector,
    /// Where the motors are, motor radians from zero.
    motor_rad: JointVector,
    /// Motor position after the backlash in the transmission, motor radians.
    transmitted_rad: JointVector,
    /// The physical configuration (mm, mm, rad); differs from the motors'
    /// idea of it once the tube has been stopped by a wall.
    q: JointVector,
    /// The inner tube's share of its pre-curvature at `q` (1 unless the
    /// bending contact straightens it), kept with `q`: every view needs it,
    /// and finding it costs several contact checks.
    shape: f64,
    time_s: f64,
    rng: ChaCha8Rng,
}

impl Plant {
    /// A plant at the configured start, motors at zero.
    pub fn new(config: &Config) -> Self {
        let p = &config.plant;
        let start = p.start_joint();
        let obstacles: Vec<Obstacle> = p.obstacles.iter().map(Obstacle::from_config).collect();
        let contact_from_mm = obstacles
            .iter()
            .map(Obstacle::lowest_z_mm)
            .fold(f64::INFINITY, f64::min)
            .max(0.0);
        let mut plant = Self {
            kinematics: CtrKinematics {
                outer_curvature: p.outer_curvature_per_mm,
                inner_curvature: p.inner_curvature_per_mm,
            },
            obstacles,
            contact_from_mm,
            pinhole: Pinhole::from_config(&config.camera),
            joint_map: JointMap::new(
                config.motors.lead_mm_per_rev,
                config.motors.rotation_gear_ratio,
                start,
            ),
            marker_mm: Vector3::from(p.marker_mm),
            motion_amplitude_mm: Vector3::from(p.target_motion.amplitude_mm),
            motion_frequency_hz: p.target_motion.frequency_hz,
            spot_radius_mm: p.spot_diameter_mm / 2.0,
            noise_px: p.noise_px,
            backlash_rad: Vector3::from(p.backlash_rad),
            deadband_rad: Vector3::from(p.deadband_rad),
            contact: p.contact.model,
            breakaway: Vector3::from(p.contact.breakaway),
            stored: JointVector::zeros(),
            motor_rad: JointVector::zeros(),
            transmitted_rad: JointVector::zeros(),
            q: start,
            shape: 1.0,
            time_s: 0.0,
            rng: ChaCha8Rng::seed_from_u64(p.seed),
        };
        plant.shape = plant.straightening(&plant.q);
        plant
    }

    /// Turns the motors by `dq` motor radians and lets the tube follow as far
    /// as backlash and obstacles allow.
    pub fn actuate(&mut self, dq: &JointVector) {
        let mut commanded = *dq;
        for i in 0..3 {
            if commanded[i].abs() < self.deadband_rad[i] {
                commanded[i] = 0.0;
            }
        }
        self.motor_rad += commanded;
        let before = self.transmitted_rad;
        for i in 0..3 {
            let half = self.backlash_rad[i] / 2.0;
            let gap = self.motor_rad[i] - self.transmitted_rad[i];
            if gap > half {
                self.transmitted_rad[i] = self.motor_rad[i] - half;
            } else if gap < -half {
                self.transmitted_rad[i] = self.motor_rad[i] + half;
            }
        }
        let joint_delta = self.joint_map.joint_delta(&(self.transmitted_rad - before));
        self.move_joints(&joint_delta);
    }

    /// Takes up the backlash of every joint that `dq` moves, in the
    /// direction it moves, without moving the tube: the next `actuate(dq)`
    /// then moves the tube by all of `dq` (unless a wall or the deadband
    /// stops it). For judging the plant (its true Jacobian is that of the
    /// tube, not of the play in the transmission), never for a law.
    pub fn take_up_backlash(&mut self, dq: &JointVector) {
        for i in 0..3 {
            if dq[i] != 0.0 {
                let half = self.backlash_rad[i] / 2.0;
                self.motor_rad[i] = self.transmitted_rad[i] + half.copysign(dq[i]);
            }
        }
    }

    /// Whether turning the motors by `dq` keeps the tube inside its
    /// physical limits (the inner tube not behind the outer tube's tip, the
    /// outer tube not into the base), whatever walls and play would do. For
    /// judging the plant: a probe that a limit would cut measures the
    /// limit, not the tube.
    pub fn within_physical_limits(&self, dq: &JointVector) -> bool {
        let q = self.q + self.joint_map.joint_delta(dq);
        self.physical_limits(q) == q
    }

    /// Moves the physical configuration in small sub-steps.
    ///
    /// A sub-step that would push the backbone into an obstacle is contact:
    ///
    /// * rigid: only the joint components that stay free are kept (the tube
    ///   slides along the wall) and the blocked part is lost, as when a real
    ///   tube is stopped;
    /// * stick-slip: the tube sticks (nothing moves: the tip stalls) and the
    ///   drive's motion is stored as bending of the tube; once the stored
    ///   motion exceeds the break-away deflection on any joint, friction
    ///   lets go and the stored motion is released as a rigid slide. A free
    ///   sub-step (the drive pulls away from the wall) first releases what
    ///   was stored, as the bent tube springs back;
    /// * soft wall: stick-slip as above, but the wall gives way, so on
    ///   break-away (or pulling away) the tube goes all the way to where
    ///   the drive has put it.
    fn move_joints(&mut self, delta: &JointVector) {
        let n = (0..3)
            .map(|i| (delta[i].abs() / SUBSTEP[i]).ceil())
            .fold(1.0_f64, f64::max)
            .min(10_000.0) as usize;
        let sub = delta / n as f64;
        for _ in 0..n {
            let candidate = self.physical_limits(self.q + sub);
            let shape = self.contact_shape(&candidate);
            match self.contact {
                ContactModel::Rigid => match shape {
                    Some(f) => self.set_q(candidate, f),
                    None => self.slide(&sub),
                },
                ContactModel::StickSlip | ContactModel::Bending | ContactModel::SoftWall => {
                    // Stick-slip acts while the tube is pressed against a
                    // wall: blocked (stick-slip), bent by it (bending) or
                    // pressing into it (soft wall).
                    let pressed = shape.is_none_or(|f| f < 1.0);
                    if !pressed && self.stored == JointVector::zeros() {
                        self.set_q(candidate, 1.0);
                        continue;
                    }
                    self.stored += sub;
                    let broke = (0..3).any(|i| self.stored[i].abs() >= self.breakaway[i]);
                    if !pressed || broke {
                        let stored = self.stored;
                        self.stored = JointVector::zeros();
                        self.release(&stored);
                    }
                }
            }
        }
    }

    /// A rigid slide by `sub`: the free joint components, one by one.
    fn slide(&mut self, sub: &JointVector) {
        for i in 0..3 {
            let mut partial = self.q;
            partial[i] += sub[i];
            let partial = self.physical_limits(partial);
            if let Some(f) = self.contact_shape(&partial) {
                self.set_q(partial, f);
            }
        }
    }

    /// Releases stored motion: into a soft wall, all of it at once (the
    /// wall gives way); else as a rigid slide, in sub-steps.
    fn release(&mut self, stored: &JointVector) {
        if self.contact == ContactModel::SoftWall {
            let caught_up = self.physical_limits(self.q + stored);
            self.set_q(caught_up, 1.0);
            return;
        }
        let n = (0..3)
            .map(|i| (stored[i].abs() / SUBSTEP[i]).ceil())
            .fold(1.0_f64, f64::max)
            .min(10_000.0) as usize;
        let sub = stored / n as f64;
        for _ in 0..n {
            let candidate = self.physical_limits(self.q + sub);
            match self.contact_shape(&candidate) {
                Some(f) => self.set_q(candidate, f),
                None => self.slide(&sub),
            }
        }
    }

    /// The friction break-away per joint in motor radians: the drive
    /// motion after which a tube held by a wall slips (zero under the rigid
    /// contact model, which has no friction). For judging the plant: a
    /// probe shorter than this measures the friction's hold, not the tube.
    pub fn breakaway_motor_rad(&self) -> JointVector {
        match self.contact {
            ContactModel::Rigid => JointVector::zeros(),
            ContactModel::StickSlip | ContactModel::Bending | ContactModel::SoftWall => {
                self.joint_map.motor_delta(&self.breakaway).abs()
            }
        }
    }

    /// Whether the tube is sticking to a wall with stored drive motion.
    pub fn is_stuck(&self) -> bool {
        self.stored != JointVector::zeros()
    }

    /// Drive motion stored as bending while the tube sticks, joint units.
    pub fn stored_motion(&self) -> JointVector {
        self.stored
    }

    /// Whether the backbone at `q` is inside every channel and clear of
    /// every obstacle (for feasibility searches).
    pub fn is_free_at(&self, q: &JointVector) -> bool {
        self.is_free(q)
    }

    /// The inner tube cannot retract behind the outer tube's tip, and the
    /// outer tube cannot retract into the base.
    fn physical_limits(&self, mut q: JointVector) -> JointVector {
        q[0] = q[0].max(0.0);
        q[1] = q[1].max(0.0);
        q
    }

    fn is_free(&self, q: &JointVector) -> bool {
        self.contact_shape(q).is_some()
    }

    /// `None` if the backbone at `q` crosses a wall, else the share of its
    /// pre-curvature the inner tube keeps there (below 1 only where the
    /// bending contact straightens it).
    fn contact_shape(&self, q: &JointVector) -> Option<f64> {
        match self.contact {
            ContactModel::Bending => self.shape_factor_near(q, self.shape),
            _ => self.nominal_free(q, &self.kinematics).then_some(1.0),
        }
    }

    /// Moves the tube to `q`, where its inner tube keeps `shape` of its
    /// pre-curvature.
    fn set_q(&mut self, q: JointVector, shape: f64) {
        self.q = q;
        self.shape = shape;
    }

    fn nominal_free(&self, q: &JointVector, k: &CtrKinematics) -> bool {
        self.obstacles.is_empty()
            || !k.backbone_blocked(q, BACKBONE_SPACING_MM, self.contact_from_mm, |p| {
                self.obstacles
                    .iter()
                    .try_fold(f64::INFINITY, |clear, o| Some(clear.min(o.clearance(p)?)))
            })
    }

    /// Bending contact: the fraction of its pre-curvature the inner tube
    /// keeps at `q` (1 = free shape; less = straightened by a wall; `None`
    /// = even straight it would cross a wall, i.e. the outer tube does).
    /// To 1/256 of the curvature, searched from the middle.
    fn shape_factor(&self, q: &JointVector) -> Option<f64> {
        self.shape_factor_near(q, 0.5)
    }

    /// [`Self::shape_factor`], searched from `hint` (the factor of a nearby
    /// configuration): the largest k/256 at which the tube is free, found by
    /// stepping from the hint instead of bisecting. A sub-step changes the
    /// factor by a few 1/256 at most, so this takes two or three contact
    /// checks where bisection takes eight; as the wall only gets in the way
    /// of more curvature, both find the same k.
    fn shape_factor_near(&self, q: &JointVector, hint: f64) -> Option<f64> {
        if self.nominal_free(q, &self.kinematics) {
            return Some(1.0);
        }
        const STEPS: f64 = 256.0;
        let free_at = |k: f64| self.nominal_free(q, &self.with_factor(k / STEPS));
        let mut k = (hint * STEPS).floor().clamp(0.0, STEPS - 1.0);
        if free_at(k) {
            while k + 1.0 < STEPS && free_at(k + 1.0) {
                k += 1.0;
            }
        } else {
            // Down to the straight tube; if even that crosses a wall, the
            // outer tube does.
            loop {
                if k == 0.0 {
                    return None;
                }
                k -= 1.0;
                if free_at(k) {
                    break;
                }
            }
        }
        Some(k / STEPS)
    }

    /// 1 unless the bending contact straightens the tube at `q`.
    fn straightening(&self, q: &JointVector) -> f64 {
        match self.contact {
            ContactModel::Bending => self.shape_factor(q).unwrap_or(0.0),
            _ => 1.0,
        }
    }

    fn with_factor(&self, f: f64) -> CtrKinematics {
        CtrKinematics {
            inner_curvature: self.kinematics.inner_curvature * f,
            ..self.kinematics
        }
    }

    /// The kinematics that hold at `q`: the free shape, or under bending
    /// contact the shape the walls leave the tube.
    fn kinematics_at(&self, q: &JointVector) -> CtrKinematics {
        self.with_factor(self.straightening(q))
    }

    /// Motor positions, radians from zero (what encoders would report).
    pub fn motor_position(&self) -> JointVector {
        self.motor_rad
    }

    /// The physical joint configuration (mm, mm, rad).
    pub fn joints(&self) -> JointVector {
        self.q
    }

    /// The tip (camera) pose.
    pub fn tip_pose(&self) -> Pose {
        self.with_factor(self.shape).tip_pose(&self.q)
    }

    /// The kinematics, for tests and studies that need closed-form checks.
    pub fn kinematics(&self) -> CtrKinematics {
        self.kinematics
    }

    /// The endoscope model.
    pub fn pinhole(&self) -> Pinhole {
        self.pinhole
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Advances simulated time (the moving target follows it).
    pub fn advance_time(&mut self, dt_s: f64) {
        self.time_s += dt_s;
    }

    /// The marker's position in the base frame now.
    pub fn marker_world(&self) -> Vector3<f64> {
        let phase = std::f64::consts::TAU * self.motion_frequency_hz * self.time_s;
        self.marker_mm + self.motion_amplitude_mm * phase.sin()
    }

    /// Moves the marker (a study jitters it between runs).
    pub fn set_marker(&mut self, marker_mm: Vector3<f64>) {
        self.marker_mm = marker_mm;
    }

    /// The noise-free view of the marker.
    pub fn view(&self) -> MarkerView {
        self.view_from(&self.tip_pose())
    }

    /// The noise-free view of the marker from configuration `q`.
    pub fn view_at(&self, q: &JointVector) -> MarkerView {
        self.view_from(&self.kinematics_at(q).tip_pose(q))
    }

    /// The noise-free view of the marker from a camera at `tip`.
    fn view_from(&self, tip: &Pose) -> MarkerView {
        let local = tip.to_local(&self.marker_world());
        let pixel = self.pinhole.project(&local);
        let depth_mm = local.z;
        let radius_px = if depth_mm > 1e-6 {
            self.pinhole.fx * self.spot_radius_mm / depth_mm
        } else {
            0.0
        };
        let visible = pixel.is_some_and(|(u, v)| self.pinhole.contains(u, v));
        MarkerView {
            pixel,
            depth_mm,
            radius_px,
            visible,
        }
    }

    /// The projected marker plus detection noise U(-e, e) px on each axis, or
    /// `None` when the marker is out of view.
    pub fn noisy_observation(&mut self) -> Option<(f64, f64)> {
        let view = self.view();
        let (u, v) = view.pixel.filter(|_| view.visible)?;
        if self.noise_px <= 0.0 {
            return Some((u, v));
        }
        let e = self.noise_px;
        Some((u + self.noise(e)?, v + self.noise(e)?))
    }

    /// One draw of U(-e, e), the same draw as `random_range(-e..=e)` but
    /// without its panic: a width 2e that is not finite (`noise_px = 1e308`)
    /// cannot be sampled. Validation bounds `plant.noise_px`, so only an
    /// unvalidated plant gets `None` here: it loses the marker (which
    /// latches STOP while servoing) instead of panicking the capture thread.
    fn noise(&mut self, e: f64) -> Option<f64> {
        UniformFloat::<f64>::sample_single_inclusive(-e, e, &mut self.rng).ok()
    }
}
