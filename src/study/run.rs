//! One servo run on the mock rig, driven exactly as the console drives the
//! bench: through the `Motors` and `Camera` traits, the same
//! [`JacobianInit`] and [`Servo`], one step per frame.

use rand::SeedableRng;
use rand::distr::uniform::{UniformFloat, UniformSampler};
use rand_chacha::ChaCha8Rng;

use crate::config::{Config, LawName};
use crate::hw::{AtJointLimit, Camera, Frame, LimitedMotors, MockRig, Motors};
use crate::servo::Jacobian;
use crate::servo::metrics::run_metrics;
use crate::servo::{
    FailReason, InitRefusal, InitResult, JacobianInit, Outcome, Pixel, RunMetrics, Servo,
};
use crate::sim::{Plant, RenderStyle};
use crate::trace::StepRecord;
use crate::units::JointVector;
use crate::units::StepLimits;
use crate::vision::{Detector, detector_from_config};

/// Turns a frame into a marker observation.
pub trait MarkerSource {
    /// The marker in `frame` (`None` = not detected) and the detection time
    /// in milliseconds (0 when no detector ran).
    fn observe(&mut self, frame: &Frame) -> anyhow::Result<(Option<Pixel>, f64)>;
}

/// Geometry-only observation: the projected marker plus the plant's
/// detection noise, as carried by `Frame::sim_marker`; no image is looked at.
#[derive(Debug, Default, Clone, Copy)]
pub struct GeometryOnly;

impl MarkerSource for GeometryOnly {
    fn observe(&mut self, frame: &Frame) -> anyhow::Result<(Option<Pixel>, f64)> {
        Ok((frame.sim_marker.map(|(u, v)| Pixel::new(u, v)), 0.0))
    }
}

/// What one run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub law: LawName,
    /// One row per control step.
    pub rows: Vec<StepRecord>,
    /// Per row: relative error of the estimate the step planned with
    /// against the plant's true Jacobian there, both in scaled units
    /// (`|J_est - J_true|_F / |J_true|_F`, see [`true_jacobian`]); NaN when
    /// the marker was not in view.
    pub jacobian_error: Vec<f64>,
    pub metrics: RunMetrics,
    /// J0 and its cond, or why initialisation refused.
    pub init: Result<InitResult, InitRefusal>,
}

pub(super) fn grab(
    camera: &mut dyn Camera,
    source: &mut dyn MarkerSource,
) -> anyhow::Result<(Option<Pixel>, f64, u64)> {
    // A dropped frame is retried a few times, as the console's capture task does.
    for _ in 0..8 {
        if let Some(frame) = camera.grab()? {
            let (m, ms) = source.observe(&frame)?;
            return Ok((m, ms, frame.index));
        }
    }
    Ok((None, 0.0, 0))
}

pub(super) fn joints(
    motors: &mut dyn Motors,
    limits: &StepLimits,
) -> anyhow::Result<(JointVector, JointVector)> {
    let pos = motors
        .poll()?
        .position_rad
        .ok_or_else(|| anyhow::anyhow!("motor position unknown"))?;
    Ok((pos, limits.map.joint_from_motor(&pos)))
}

/// Runs `law` on a fresh mock rig built from `config`, with `source`
/// turning frames into observations and `rng_seed` seeding the PSO.
pub fn run_on_rig(
    config: &Config,
    law: LawName,
    rng_seed: u64,
    camera_factory: impl FnOnce(&MockRig) -> anyhow::Result<Box<dyn Camera>>,
    source: &mut dyn MarkerSource,
) -> anyhow::Result<RunResult> {
    let rig = MockRig::new(config);
    let limits = config.motors.step_limits();
    let mut motors = LimitedMotors::new(rig.motors(), limits.clone(), AtJointLimit::Clamp);
    let mut camera = camera_factory(&rig)?;
    let mut rng = ChaCha8Rng::seed_from_u64(rng_seed);
    let dt = 1.0 / config.camera.fps;

    let mut init = JacobianInit::new(&config.servo);
    let mut applied = None;
    loop {
        while init.wants_observation() {
            let (m, _, _) = grab(camera.as_mut(), source)?;
            match applied.take() {
                Some(a) => init.observe_applied(&a, m),
                None => init.observe(m),
            }
        }
        let Some(dq) = init.next_move() else { break };
        applied = Some(motors.start_move(&dq)?);
    }
    let init = init.result().unwrap_or_else(|| {
        Err(InitRefusal::OutOfOrder(
            "initialisation did not finish".into(),
        ))
    });
    let (j0, noise) = match &init {
        Ok(r) => (r.j0, r.displacement_noise_px2),
        Err(_) => {
            return Ok(RunResult {
                law,
                rows: Vec::new(),
                jacobian_error: Vec::new(),
                metrics: run_metrics(&[], Outcome::Failed(FailReason::InitRefused)),
                init,
            });
        }
    };

    let mut servo = Servo::new(config, law, j0);
    servo.assume_displacement_noise(noise);
    let scale = servo.joint_scale();
    let mut applied = JointVector::zeros();
    let mut rows = Vec::new();
    let mut jacobian_error = Vec::new();
    let outcome = loop {
        let (marker, detect_ms, index) = grab(camera.as_mut(), source)?;
        let (pos, _) = joints(&mut motors, &limits)?;
        let out = servo.step(marker, &applied, &pos, &mut rng);
        let truth = true_jacobian(&rig.plant(), &scale);
        jacobian_error.push(match truth {
            Some(t) if t.norm() > 0.0 => (out.jacobian_scaled - t).norm() / t.norm(),
            _ => f64::NAN,
        });
        applied = if out.dq.iter().any(|v| *v != 0.0) {
            motors.start_move(&out.dq)?
        } else {
            JointVector::zeros()
        };
        let (_, q_after) = joints(&mut motors, &limits)?;
        let mut row = out.to_record(rows.len(), index as f64 * dt, &q_after);
        row.detect_ms = detect_ms;
        rows.push(row);
        match out.status {
            crate::servo::StepStatus::Reached => break Outcome::Reached,
            crate::servo::StepStatus::Failed(r) => break Outcome::Failed(r),
            _ => {}
        }
    };
    Ok(RunResult {
        law,
        metrics: run_metrics(&rows, outcome),
        rows,
        jacobian_error,
        init,
    })
}

/// The probe of [`true_jacobian`], scaled joint units: small, so that the
/// difference is local.
const PROBE_SCALED: f64 = 0.1;
/// A probe that friction held is repeated this many break-aways long.
const PAST_BREAKAWAY: f64 = 1.25;

/// The plant's true image Jacobian now, pixels per scaled joint unit:
/// central differences of the noise-free view over copies of the plant
/// moved by +-0.1 scaled unit per motor, so contact and deadband act on
/// them as on the real move. Each copy first takes up its backlash in the
/// probe's direction: the probe is smaller than the play of the confined
/// study (q3: 0.005 rad against 0.009 rad), and through the play one side
/// of the difference would not move at all, halving the column of a joint
/// that moves the tube freely. Where a physical limit would cut one probe
/// (singular3 starts with the inner tube hidden, at its limit) the
/// difference is one-sided on the free side, for the same reason.
///
/// A tube pressed into a wall has a zero column on that side: this is the
/// local Jacobian, the one that the Jacobian error of the studies compares
/// an estimate with. `None` when a view is missing. For judging only: no
/// law sees it.
pub fn true_jacobian(plant: &Plant, scale: &JointVector) -> Option<Jacobian> {
    true_jacobian_with(plant, scale, &JointVector::zeros())
}

/// [`true_jacobian`], but where friction holds a copy against a wall
/// (stick-slip or bending contact) the column is probed again past the
/// friction's break-away ([`Plant::breakaway_motor_rad`]): a held tube
/// does not move for a short probe, so its short column is zero, or halved
/// with one side free, while a servo step longer than the break-away does
/// move it. The oracle plans on this one: until 2026-12-22 it planned on
/// the local Jacobian and stopped on a zero Jacobian in most draws of the
/// bending channel, whose way is open (docs/servo.md). For judging only.
pub fn slipping_jacobian(plant: &Plant, scale: &JointVector) -> Option<Jacobian> {
    true_jacobian_with(plant, scale, &plant.breakaway_motor_rad())
}

/// The true Jacobian with probes of 0.1 scaled unit, and where friction
/// held a probe's tube, probes `PAST_BREAKAWAY` times `breakaway` long
/// (motor radians; zero: never).
fn true_jacobian_with(
    plant: &Plant,
    scale: &JointVector,
    breakaway: &JointVector,
) -> Option<Jacobian> {
    let mut j = Jacobian::zeros();
    for i in 0..3 {
        let short = PROBE_SCALED * scale[i];
        let (mut column, held) = jacobian_column(plant, i, short)?;
        let past = PAST_BREAKAWAY * breakaway[i];
        if held && past > short {
            column = jacobian_column(plant, i, past)?.0;
        }
        j.set_column(i, &(column * scale[i]));
    }
    Some(j)
}

/// Column `joint` of the true Jacobian from probes of `probe_rad` motor
/// radians, in pixels per motor radian, and whether friction held the tube
/// in any of the probes.
fn jacobian_column(plant: &Plant, joint: usize, probe_rad: f64) -> Option<(Pixel, bool)> {
    let mut dq = JointVector::zeros();
    dq[joint] = probe_rad;
    let mut held = false;
    let mut view = |d: &JointVector| {
        let mut p = plant.clone();
        p.take_up_backlash(d);
        p.actuate(d);
        held |= p.is_stuck();
        let v = p.view();
        v.pixel.filter(|_| v.visible).map(|(u, w)| Pixel::new(u, w))
    };
    // Central where both sides are free; one-sided where a physical
    // limit (e.g. the inner tube hidden) would cut one probe, else the
    // column would come out halved.
    let column = match (
        plant.within_physical_limits(&dq),
        plant.within_physical_limits(&-dq),
    ) {
        (true, true) => (view(&dq)? - view(&-dq)?) / (2.0 * probe_rad),
        (true, false) => (view(&dq)? - view(&JointVector::zeros())?) / probe_rad,
        (false, true) => (view(&JointVector::zeros())? - view(&-dq)?) / probe_rad,
        (false, false) => Pixel::zeros(),
    };
    Some((column, held))
}

/// A geometry-only run (no rendering, no detector): fast, for the studies'
/// default and for tests.
pub fn run_geometry(config: &Config, law: LawName, rng_seed: u64) -> anyhow::Result<RunResult> {
    let cfg = config.clone();
    run_on_rig(
        config,
        law,
        rng_seed,
        move |rig| Ok(Box::new(rig.geometry_camera(&cfg))),
        &mut GeometryOnly,
    )
}

/// The full pipeline's observation: the adopted detector (tracked
/// intensity+gradient, from `[detector]`) on the rendered frame, plus the
/// study's detection noise U(+-e) px per axis (the paper added its noise "when
/// detecting the target position"; a rendered frame carries none of the
/// plant's geometry noise).
pub struct Detected {
    detector: Box<dyn Detector + Send>,
    noise_px: f64,
    rng: ChaCha8Rng,
}

impl Detected {
    pub fn new(config: &Config, noise_seed: u64) -> Self {
        Self {
            detector: detector_from_config(&config.detector),
            noise_px: config.plant.noise_px,
            rng: ChaCha8Rng::seed_from_u64(noise_seed),
        }
    }
}

impl MarkerSource for Detected {
    fn observe(&mut self, frame: &Frame) -> anyhow::Result<(Option<Pixel>, f64)> {
        let t0 = std::time::Instant::now();
        let marker = self.detector.detect(&frame.image)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let e = self.noise_px;
        // A noise range no sampler can draw from loses the marker (as in
        // the plant) instead of panicking; validation keeps it far away.
        let mut noise = || UniformFloat::<f64>::sample_single_inclusive(-e, e, &mut self.rng).ok();
        Ok((
            marker.and_then(|m| {
                if e > 0.0 {
                    Some(Pixel::new(m.u + noise()?, m.v + noise()?))
                } else {
                    Some(Pixel::new(m.u, m.v))
                }
            }),
            ms,
        ))
    }
}

/// The full pipeline: each step renders a synthetic frame of the plant and
/// runs the adopted marker detector on it (see [`Detected`]).
pub fn run_full_pipeline(
    config: &Config,
    law: LawName,
    rng_seed: u64,
) -> anyhow::Result<RunResult> {
    let cfg = config.clone();
    let mut source = Detected::new(config, config.plant.seed ^ 0x5EED);
    run_on_rig(
        config,
        law,
        rng_seed,
        move |rig| {
            let camera = rig
                .camera(&cfg, RenderStyle::default())
                .map_err(anyhow::Error::msg)?;
            Ok(Box::new(camera))
        },
        &mut source,
    )
}
