//! Typed configuration: one struct per TOML section, defaults that equal
//! `config/default.toml` (mock hardware, the paper's Table 2), and validation.
//!
//! Every struct rejects unknown keys (`deny_unknown_fields`) so that a typo in
//! a bench config fails loudly instead of silently running on a default.
//! Loading and error formatting (`PATH:LINE: key: reason`) live in
//! [`load`]; semantic checks (ranges, consistency) live in [`validate`].

mod arrays;
pub mod load;
pub mod validate;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub use load::{ConfigError, error_at_key, load_config, parse_config};

use crate::units::{JointMap, JointVector, StepLimits};

/// Where the default config lives, relative to the working directory: the
/// file [`TEMPLATE`] is built from.
pub const DEFAULT_CONFIG: &str = "config/default.toml";

/// The documented default config file, as printed by `--print-config-template`.
pub const TEMPLATE: &str = include_str!("../config/default.toml");

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub camera: CameraConfig,
    pub plant: PlantConfig,
    pub motors: MotorsConfig,
    pub detector: DetectorConfig,
    pub servo: ServoConfig,
    pub safety: SafetyConfig,
    pub record: RecordConfig,
    pub console: ConsoleConfig,
    pub study: StudyConfig,
}

impl Config {
    /// Motor-radian <-> joint-unit conversion described by `[motors]`.
    pub fn joint_map(&self) -> JointMap {
        self.motors.joint_map()
    }

    /// Sets `motors.joint_at_zero` to the plant start (q3 in degrees).
    ///
    /// The mock motors read zero where the simulated plant starts, so with
    /// the mock driver the two must agree. The loader calls this when a
    /// file leaves `joint_at_zero` out, and a sweep of a `plant.start_*`
    /// key keeps them together: a lab that models its own start need not
    /// repeat it in `[motors]`, in other units.
    pub fn zero_motors_at_plant_start(&mut self) {
        let p = &self.plant;
        self.motors.joint_at_zero = [
            p.start_s1_mm,
            p.start_s2_mm,
            p.start_theta2_rad.to_degrees(),
        ];
    }
}

/// Where frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraSource {
    /// The synthetic endoscope over the simulated plant.
    Sim,
    /// An OpenCV capture device index (`/dev/videoN`).
    Device(i32),
    /// A video file, played back frame by frame.
    File(PathBuf),
    /// A network stream read through OpenCV's FFmpeg backend (an IP
    /// camera, an endoscope processor's streaming output): a URL whose
    /// scheme is one of [`STREAM_SCHEMES`].
    Stream(String),
}

/// The URL schemes a stream source may use: FFmpeg's network protocols
/// that carry live video.
pub const STREAM_SCHEMES: [&str; 9] = [
    "rtsp", "rtsps", "rtmp", "rtp", "udp", "tcp", "http", "https", "srt",
];

/// A stream URL's source, or why it is not one; `None` when `text` is not
/// a URL at all (no `://`), i.e. a file path.
fn stream_source(text: &str) -> Option<Result<CameraSource, String>> {
    let (scheme, rest) = text.split_once("://")?;
    let known = STREAM_SCHEMES.contains(&scheme.to_ascii_lowercase().as_str());
    Some(match (known, rest.is_empty()) {
        (false, _) => Err(format!(
            "unknown stream scheme `{scheme}://` (known: {})",
            STREAM_SCHEMES.join(", ")
        )),
        (true, true) => Err(format!("stream URL `{text}` names no host")),
        (true, false) => Ok(CameraSource::Stream(text.to_string())),
    })
}

impl Serialize for CameraSource {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            CameraSource::Sim => s.serialize_str("sim"),
            CameraSource::Device(i) => s.serialize_i64(i64::from(*i)),
            CameraSource::File(p) => s.serialize_str(&p.to_string_lossy()),
            CameraSource::Stream(url) => s.serialize_str(url),
        }
    }
}

impl<'de> Deserialize<'de> for CameraSource {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Index(i64),
            Text(String),
        }
        match Raw::deserialize(d).map_err(|_| {
            serde::de::Error::custom(
                "expected \"sim\", a device index such as 0, a video file path or a stream URL",
            )
        })? {
            Raw::Index(i) => i32::try_from(i)
                .ok()
                .filter(|i| *i >= 0)
                .map(CameraSource::Device)
                .ok_or_else(|| {
                    serde::de::Error::custom("device index must be between 0 and 2147483647")
                }),
            Raw::Text(t) if t == "sim" => Ok(CameraSource::Sim),
            Raw::Text(t) if t.is_empty() => Err(serde::de::Error::custom("empty camera source")),
            Raw::Text(t) => match stream_source(&t) {
                Some(stream) => stream.map_err(serde::de::Error::custom),
                None => Ok(CameraSource::File(PathBuf::from(t))),
            },
        }
    }
}

/// `[camera]`: source, resolution and pinhole intrinsics (Table 2 defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    pub source: CameraSource,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub fps: f64,
    /// A live device's frame counts as grabbed only this many reads later
    /// (`runtime::capture`), so that a frame waiting in the driver's queue
    /// when a move ended is never taken for one seen after it.
    pub settle_frames: u32,
    /// With the simulated camera: a photograph drawn as the tissue instead
    /// of the procedural texture ("" = procedural), so the loop can be tried
    /// on real colours and texture (`sim::photo_tissue`).
    pub tissue_photo: String,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            source: CameraSource::Sim,
            width: 720,
            height: 576,
            fx: 682.7,
            fy: 682.7,
            cx: 320.0,
            cy: 240.0,
            fps: 30.0,
            settle_frames: 2,
            tissue_photo: String::new(),
        }
    }
}

/// One obstacle in the simulated environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum ObstacleConfig {
    /// A rectangular channel (Fig. 11): free space inside, walls around it.
    /// Along the insertion axis z the channel spans `entry_z_mm ..
    /// entry_z_mm + length_mm`; inside that span every point of the tube
    /// must stay within `width_mm` (x) by `height_mm` (y) around `center_xy_mm`.
    Channel {
        #[serde(deserialize_with = "arrays::exact")]
        center_xy_mm: [f64; 2],
        entry_z_mm: f64,
        length_mm: f64,
        width_mm: f64,
        height_mm: f64,
    },
    /// A solid axis-aligned block the tube cannot enter.
    Block {
        #[serde(deserialize_with = "arrays::exact")]
        min_mm: [f64; 3],
        #[serde(deserialize_with = "arrays::exact")]
        max_mm: [f64; 3],
    },
}

/// `[plant.target_motion]`: a respiration-like sinusoidal motion of the marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TargetMotionConfig {
    #[serde(deserialize_with = "arrays::exact")]
    pub amplitude_mm: [f64; 3],
    pub frequency_hz: f64,
}

impl Default for TargetMotionConfig {
    fn default() -> Self {
        Self {
            amplitude_mm: [0.0; 3],
            frequency_hz: 0.25,
        }
    }
}

/// How the tube behaves when a motion would push it into an obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactModel {
    /// A rigid, frictionless wall: the blocked joint components are lost at
    /// once and the free ones slide along the wall.
    Rigid,
    /// Coulomb friction against the wall with the tube's compliance in
    /// series: while pressed against the wall the tube sticks (the tip
    /// stalls, the drive's motion is stored as bending of the tube), until
    /// the stored motion exceeds the break-away deflection; then it slips,
    /// the stored motion is released as far as the wall lets it (sliding),
    /// and the rest is lost as with a rigid wall.
    StickSlip,
    /// The pre-curved inner tube bends against the wall: where its free
    /// shape would cross a wall, the wall straightens it (its curvature is
    /// reduced until the backbone just fits), so the tube keeps moving
    /// inside the channel with a changed tip pose; while it is pressed
    /// against the wall, friction makes it stick and slip as in
    /// `stick-slip`. Only the outer tube meeting a wall blocks as rigid.
    Bending,
    /// A soft wall (a silicone-lined phantom, mucosa): it gives way, so the
    /// tube keeps the shape and pose its joints give it, but while the
    /// backbone presses into the wall friction holds the tube as in
    /// `stick-slip`; on break-away the tube springs to where the drive has
    /// put it, and nothing of the motion is lost. The tip stalls for a
    /// while and then catches up: the paper's "singular configuration 4"
    /// without a wall that changes the kinematics.
    SoftWall,
}

/// `[plant.contact]`: the contact model of the tube with obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    pub model: ContactModel,
    /// Stick-slip break-away: drive motion stored while stuck before the
    /// tube slips, per joint (mm, mm, rad).
    #[serde(deserialize_with = "arrays::exact")]
    pub breakaway: [f64; 3],
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            model: ContactModel::Rigid,
            breakaway: [1.0, 1.0, 0.013],
        }
    }
}

/// `[plant]`: the simulated CTR (Section II, Table 2) and its world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    pub outer_curvature_per_mm: f64,
    pub inner_curvature_per_mm: f64,
    pub start_s1_mm: f64,
    pub start_s2_mm: f64,
    pub start_theta2_rad: f64,
    #[serde(deserialize_with = "arrays::exact")]
    pub marker_mm: [f64; 3],
    pub spot_diameter_mm: f64,
    pub noise_px: f64,
    #[serde(deserialize_with = "arrays::exact")]
    pub backlash_rad: [f64; 3],
    #[serde(deserialize_with = "arrays::exact")]
    pub deadband_rad: [f64; 3],
    pub seed: u64,
    pub target_motion: TargetMotionConfig,
    pub contact: ContactConfig,
    pub obstacles: Vec<ObstacleConfig>,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            outer_curvature_per_mm: 0.0,
            inner_curvature_per_mm: 0.0125,
            start_s1_mm: 50.0,
            start_s2_mm: 50.0,
            start_theta2_rad: 0.0,
            marker_mm: [80.0, 20.0, 150.0],
            spot_diameter_mm: 2.0,
            noise_px: 0.0,
            backlash_rad: [0.0; 3],
            deadband_rad: [0.0; 3],
            seed: 1,
            target_motion: TargetMotionConfig::default(),
            contact: ContactConfig::default(),
            obstacles: Vec::new(),
        }
    }
}

impl PlantConfig {
    /// The joint values (mm, mm, rad) the plant starts at.
    pub fn start_joint(&self) -> JointVector {
        JointVector::new(self.start_s1_mm, self.start_s2_mm, self.start_theta2_rad)
    }
}

/// Which motor driver runs the joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MotorDriver {
    Mock,
    Grbl,
}

/// `[motors]`: driver, link and the mechanics between motor and joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorsConfig {
    pub driver: MotorDriver,
    pub port: String,
    pub baud: u32,
    /// Lead of the q1 and q2 translation stages, mm per motor revolution.
    #[serde(deserialize_with = "arrays::exact")]
    pub lead_mm_per_rev: [f64; 2],
    /// Motor radians per radian of inner-tube rotation (q3).
    pub rotation_gear_ratio: f64,
    /// Joint values (mm, mm, deg) when every motor reads zero.
    #[serde(deserialize_with = "arrays::exact")]
    pub joint_at_zero: [f64; 3],
    /// Lower joint limits (mm, mm, deg).
    #[serde(deserialize_with = "arrays::exact")]
    pub q_min: [f64; 3],
    /// Upper joint limits (mm, mm, deg).
    #[serde(deserialize_with = "arrays::exact")]
    pub q_max: [f64; 3],
    /// Largest increment one step may command, per motor, in motor radians.
    #[serde(deserialize_with = "arrays::exact")]
    pub max_step_rad: [f64; 3],
    /// Time one commanded step is expected to take, seconds.
    pub step_duration_s: f64,
    /// `[motors.grbl]`: the GRBL 1.1 driver (unused by mock).
    pub grbl: GrblConfig,
}

impl Default for MotorsConfig {
    fn default() -> Self {
        Self {
            driver: MotorDriver::Mock,
            port: String::new(),
            baud: 115_200,
            lead_mm_per_rev: [8.0, 8.0],
            rotation_gear_ratio: 1.0,
            joint_at_zero: [50.0, 50.0, 0.0],
            q_min: [20.0, 0.0, -180.0],
            q_max: [120.0, 100.0, 180.0],
            max_step_rad: [2.0, 2.0, 0.2],
            step_duration_s: 0.1,
            grbl: GrblConfig::default(),
        }
    }
}

/// `[motors.grbl]`: what the GRBL controller is expected to be set to, and
/// the link's timing. Axes: X = q1 (mm), Y = q2 (mm), Z = q3 (radians of
/// inner-tube rotation, so `$102` is steps per radian).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GrblConfig {
    /// GRBL Z units per radian of q3: 1 (radians, the default) or
    /// 57.29578 (degrees). GRBL reports positions with 3 decimals, so
    /// degrees read back 57x finer (0.001 deg) than radians (1 mrad).
    pub z_units_per_rad: f64,
    /// Expected `$100..$102`: X, Y steps/mm, Z steps per Z unit. Checked
    /// at connect.
    #[serde(deserialize_with = "arrays::exact")]
    pub steps_per_unit: [f64; 3],
    /// Jog feed caps (and expected `$110..$112`): X, Y mm/min, Z units/min.
    #[serde(deserialize_with = "arrays::exact")]
    pub max_rate_per_min: [f64; 3],
    /// Background status queries (`?`) per second.
    pub poll_hz: f64,
    /// Wait for the `Grbl 1.1` banner after opening the port (DTR reset).
    pub banner_timeout_ms: u64,
    /// Wait for `ok`/`error:N` to a line before latching a link fault.
    pub reply_timeout_ms: u64,
    /// Bound from STOP to motion ended before a soft reset is sent.
    pub stop_confirm_ms: u64,
    /// A write that blocks this long is a link fault.
    pub write_timeout_ms: u64,
    /// Unparseable lines in a row that latch a link fault.
    pub max_garbage_lines: u32,
}

impl Default for GrblConfig {
    fn default() -> Self {
        Self {
            z_units_per_rad: 1.0,
            steps_per_unit: [400.0, 400.0, 509.3],
            max_rate_per_min: [600.0, 600.0, 60.0],
            poll_hz: 20.0,
            banner_timeout_ms: 2500,
            reply_timeout_ms: 1000,
            stop_confirm_ms: 500,
            write_timeout_ms: 100,
            max_garbage_lines: 3,
        }
    }
}

impl MotorsConfig {
    /// Motor-radian <-> joint-unit conversion.
    pub fn joint_map(&self) -> JointMap {
        JointMap::new(
            self.lead_mm_per_rev,
            self.rotation_gear_ratio,
            degrees_to_internal(self.joint_at_zero),
        )
    }

    /// Lower joint limits in internal units (mm, mm, rad).
    pub fn q_min_internal(&self) -> JointVector {
        degrees_to_internal(self.q_min)
    }

    /// Upper joint limits in internal units (mm, mm, rad).
    pub fn q_max_internal(&self) -> JointVector {
        degrees_to_internal(self.q_max)
    }

    /// The limits every commanded step must respect.
    pub fn step_limits(&self) -> StepLimits {
        StepLimits {
            map: self.joint_map(),
            q_min: self.q_min_internal(),
            q_max: self.q_max_internal(),
            max_step_rad: JointVector::from(self.max_step_rad),
        }
    }
}

/// Converts a (mm, mm, deg) triple from the config into (mm, mm, rad).
fn degrees_to_internal(q: [f64; 3]) -> JointVector {
    JointVector::new(q[0], q[1], q[2].to_radians())
}

/// The marker detection methods of Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DetectorMethod {
    IntensityGradient,
    Intensity,
    Mr,
    Bd,
}

/// `[detector]`: constants of the marker detectors (Section III).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    pub method: DetectorMethod,
    /// Weight of the grey image in P = lambda*I + mu*R.
    pub lambda: f64,
    /// Weight of the red channel in P = lambda*I + mu*R.
    pub mu: f64,
    /// Threshold on the gradient image G (Eq. 3), 0..255.
    pub gradient_threshold: f64,
    /// Threshold on P, 0..255. The intensity-only method uses it as the
    /// paper does; intensity+gradient as a cap on its relative threshold.
    pub intensity_threshold: f64,
    /// Intensity+gradient: a local maximum of P on the half-size frame is a
    /// candidate when its 3x3 mean stands this far above the mean P of the
    /// tissue around it, 1..255.
    pub spot_contrast: f64,
    /// Side of the square morphological kernel, pixels (odd).
    pub morph_kernel_px: u32,
    /// Contours smaller than this are ignored, pixels.
    pub min_area_px: f64,
    /// Half-size of the first tracking window, pixels.
    pub track_window_px: u32,
    /// Intensity+gradient, optional gate on the winner (0 = off): the halo
    /// (a band around it) must be redder, R / max(G, B) in linear light,
    /// than the tissue by this fraction, 0..1.
    pub halo_red_gain: f64,
    /// ... and this fraction of the halo's red gain over the tissue must
    /// exceed its green and blue gains (a white highlight gains all alike),
    /// 0..1. Both 0 (the default): no gate; the spot score weighs colour.
    pub halo_red_dominance: f64,
    /// Intensity+gradient: when the best candidate's log-odds of being the
    /// spot are less than this above the log of its rivals' summed odds
    /// (the candidates apart from it), report no marker rather than guess,
    /// 0..20 (0 = never abstain, the paper's rule). Given that one of them
    /// is the spot, the best is it with probability sigmoid(difference): 1
    /// means abstain below 73 %, whatever the probabilities are (0.9999
    /// against 0.94 is a clear choice; 0.6 against 0.5 is not).
    pub abstain_log_odds: f64,
    /// Intensity+gradient: the best candidate's probability of being the
    /// spot (the learned score, see `vision::spot`) must reach this for a
    /// marker to be reported, 0..1 (0 = a marker in every frame with a
    /// candidate, as the paper's rule).
    pub spot_score_min: f64,
    /// Tracked intensity+gradient: inside the window around a tracked
    /// marker the floor is the smaller of this and `spot_score_min`, 0..1
    /// (1, the default: the same floor everywhere). A track is a prior that
    /// the marker is near its last position, so a strict full-frame floor
    /// (acquiring) can go with a lax one in the window (keeping).
    pub track_score_min: f64,
    /// Intensity+gradient: the endoscope's circular field of view, `[cx,
    /// cy, r]` in frame pixels, or empty for the whole frame. Outside it
    /// the frame is black, which the search would take for dark tissue
    /// (see `vision::field_of_view`).
    pub field_of_view_px: Vec<f64>,
    /// MR/BD: saliency threshold as a fraction of the map's maximum (0..1).
    pub saliency_threshold: f64,
    /// MR/BD: the frame is shrunk by this integer factor before SLIC.
    pub saliency_downsample: u32,
    /// MR/BD: SLIC region size on the shrunk frame, pixels.
    pub superpixel_size_px: u32,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            method: DetectorMethod::IntensityGradient,
            lambda: 0.6,
            mu: 0.4,
            gradient_threshold: 40.0,
            intensity_threshold: 220.0,
            morph_kernel_px: 3,
            min_area_px: 4.0,
            track_window_px: 48,
            spot_contrast: 20.0,
            halo_red_gain: 0.0,
            halo_red_dominance: 0.0,
            abstain_log_odds: 1.0,
            spot_score_min: 0.35,
            track_score_min: 1.0,
            field_of_view_px: Vec::new(),
            saliency_threshold: 0.5,
            saliency_downsample: 2,
            superpixel_size_px: 10,
        }
    }
}

/// The servo laws: the paper's four and ours (`jo-robust`, see
/// `servo::law`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LawName {
    Mfvs,
    Gp,
    JoCn,
    JoCnd,
    JoRobust,
}

/// `[servo]`: the control loop (Sections IV and V).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoConfig {
    pub law: LawName,
    /// Reference step on the image plane, pixels (Eq. 5).
    pub eta_px: f64,
    /// Constant Broyden update rate (Eq. 18).
    pub kappa: f64,
    pub kappa_min: f64,
    pub kappa_max: f64,
    /// Null-space gain of SRVS-GP (Eq. 19).
    pub gamma: f64,
    /// Relative rise of cond over cond(J_k) that triggers the PSO.
    pub cond_rise_threshold: f64,
    pub pso_particles: usize,
    pub pso_max_iterations: usize,
    pub pso_inertia: f64,
    pub pso_c1: f64,
    pub pso_c2: f64,
    /// The PSO stops when the global best changes less than this ...
    pub pso_tolerance: f64,
    /// ... over this many consecutive iterations.
    pub pso_stall_iterations: usize,
    /// Target position on the image, pixels.
    #[serde(deserialize_with = "arrays::exact")]
    pub target_px: [f64; 2],
    /// The task is done when the marker is within this radius of the target.
    pub target_radius_px: f64,
    /// Jacobian initialisation increment per motor, motor radians (Eq. 7).
    #[serde(deserialize_with = "arrays::exact")]
    pub init_step_rad: [f64; 3],
    /// Observations averaged at each of the initialisation's seven poses:
    /// the robot stands still there, so detection noise as large as a
    /// jog's motion is averaged out at the cost of frames, not motion.
    pub init_frames_per_pose: usize,
    /// Frames in a row without a marker that the initialisation waits
    /// through at one pose before it refuses: the robot stands still
    /// there, so a frame the detector missed (a glint, a flicker) costs a
    /// frame, not the whole initialisation.
    pub init_missed_frames: usize,
    /// Skip the Broyden update when |dq| is below this, motor radians.
    pub min_dq_rad: f64,
    /// Skip the Broyden update when the marker moved less than this, pixels.
    pub noise_floor_px: f64,
    /// Give up after this many steps.
    pub max_steps: usize,
    /// Motor radians per scaled joint unit, per joint. The laws estimate,
    /// condition, optimise and invert J in scaled units (px per unit), so
    /// that cond compares joints that move the spot comparably instead of
    /// millimetre-lead screws against a direct-drive rotation. 0 = the
    /// joint's `init_step_rad` (the increment the operator chose to move
    /// the spot visibly).
    #[serde(deserialize_with = "arrays::exact")]
    pub joint_scale_rad: [f64; 3],
    /// `jo-robust`: initial standard deviation of each entry of J0, as a
    /// fraction of J0's rms entry (how much the 6-move initialisation is
    /// trusted).
    pub robust_initial_sd: f64,
    /// `jo-robust`: random-walk drift of each entry of J per step, as a
    /// fraction of J0's rms entry (how fast the true Jacobian may change).
    pub robust_drift: f64,
    /// `jo-robust`: smoothing factor of the running estimate of the
    /// detection-noise variance from the innovations, 0..1.
    pub robust_noise_alpha: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            law: LawName::JoCn,
            eta_px: 10.0,
            kappa: 0.5,
            kappa_min: 0.0,
            kappa_max: 1.0,
            gamma: 0.05,
            cond_rise_threshold: 0.05,
            pso_particles: 50,
            pso_max_iterations: 50,
            pso_inertia: 0.8,
            pso_c1: 2.0,
            pso_c2: 2.0,
            pso_tolerance: 1e-6,
            pso_stall_iterations: 5,
            target_px: [320.0, 240.0],
            target_radius_px: 5.0,
            init_step_rad: [1.0, 1.0, 0.05],
            init_frames_per_pose: 1,
            init_missed_frames: 3,
            min_dq_rad: 1e-4,
            noise_floor_px: 0.5,
            max_steps: 300,
            joint_scale_rad: [0.0; 3],
            robust_initial_sd: 0.5,
            robust_drift: 0.02,
            robust_noise_alpha: 0.1,
        }
    }
}

impl ServoConfig {
    /// Motor radians per scaled joint unit (`joint_scale_rad`, a zero or
    /// unusable entry falling back to `init_step_rad`, then to 1).
    pub fn joint_scale(&self) -> JointVector {
        JointVector::from_fn(|i, _| {
            [self.joint_scale_rad[i], self.init_step_rad[i], 1.0]
                .into_iter()
                .find(|v| v.is_finite() && *v > 0.0)
                .unwrap_or(1.0)
        })
    }
}

/// `[safety]`: watchdogs that latch the STOP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Consecutive frames without a marker before STOP while servoing.
    pub marker_lost_frames: u32,
    /// Servo moves in a row after which the camera showed the same image
    /// as after the move before (a frozen feed) before STOP
    /// (`runtime::frozen_feed`).
    pub frozen_camera_moves: u32,
    /// UI heartbeat timeout, milliseconds.
    pub heartbeat_timeout_ms: u64,
    /// Motor link silence before STOP, milliseconds.
    pub link_timeout_ms: u64,
    /// Condition number above which servoing stops.
    pub cond_hard_limit: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            marker_lost_frames: 10,
            frozen_camera_moves: 3,
            heartbeat_timeout_ms: 1000,
            link_timeout_ms: 500,
            cond_hard_limit: 1.0e4,
        }
    }
}

/// `[study.confined]`: the confined-channel scenario of `ctrvs sim`
/// (Sec. VI.C, Fig. 11), so a lab can model its own phantom.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConfinedStudyConfig {
    /// The channel: axis in the base x-y plane, entry along z, L x W x H (mm).
    #[serde(deserialize_with = "arrays::exact")]
    pub center_xy_mm: [f64; 2],
    pub entry_z_mm: f64,
    pub length_mm: f64,
    pub width_mm: f64,
    pub height_mm: f64,
    /// Contact of the tube with the channel walls in this study.
    pub contact: ContactConfig,
    /// Transmission backlash per motor in this study, motor rad.
    #[serde(deserialize_with = "arrays::exact")]
    pub backlash_rad: [f64; 3],
    /// Uniform +- jitter of the start (mm, mm, rad) and of the marker (mm).
    #[serde(deserialize_with = "arrays::exact")]
    pub start_jitter: [f64; 3],
    pub marker_jitter_mm: f64,
    /// Detection noise U(+-e) px in this study.
    pub noise_px: f64,
    /// Draws tried per run until one has a start inside the channel, the
    /// marker in view and a target reachable with the tube inside.
    pub max_draws: usize,
}

impl Default for ConfinedStudyConfig {
    fn default() -> Self {
        Self {
            center_xy_mm: [0.0, 0.0],
            entry_z_mm: 45.0,
            length_mm: 32.0,
            width_mm: 16.0,
            height_mm: 9.0,
            contact: ContactConfig {
                model: ContactModel::Bending,
                ..ContactConfig::default()
            },
            backlash_rad: [0.04, 0.04, 0.009],
            start_jitter: [2.0, 2.0, 0.05],
            marker_jitter_mm: 5.0,
            noise_px: 0.0,
            max_draws: 100,
        }
    }
}

/// `[study.noise]`: detection noise levels of the noise study, U(+-e) px.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseStudyConfig {
    pub levels_px: Vec<f64>,
}

impl Default for NoiseStudyConfig {
    fn default() -> Self {
        Self {
            levels_px: vec![5.0, 10.0, 15.0, 20.0],
        }
    }
}

/// `[study.singular3]`: singular configuration 3 (Sec. VI.B.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Singular3StudyConfig {
    /// How far the inner tube is out of the outer tube at the start, mm
    /// (0 = hidden: the robot is straight, Sec. VI.B.1).
    pub inner_extension_mm: f64,
    /// Marker depth along the start camera's optical axis, mm.
    pub depth_mm: f64,
    /// Start offset of the marker from the principal point, px.
    pub offset_px: f64,
    /// Detection noise U(+-e) px.
    pub noise_px: f64,
}

impl Default for Singular3StudyConfig {
    fn default() -> Self {
        Self {
            inner_extension_mm: 0.0,
            depth_mm: 100.0,
            offset_px: 80.0,
            noise_px: 5.0,
        }
    }
}

/// `[study]`: the scenarios of `ctrvs sim`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct StudyConfig {
    pub confined: ConfinedStudyConfig,
    pub noise: NoiseStudyConfig,
    pub singular3: Singular3StudyConfig,
}

/// `[record]`: where run logs go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    pub enabled: bool,
    pub dir: PathBuf,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            dir: PathBuf::from("runs"),
        }
    }
}

/// `[console]`: the operator console's keymap and display.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConsoleConfig {
    /// A keymap merged over keymaps/default.toml; empty = the default alone.
    pub keymap: String,
    /// Upper bound of the redraw rate, Hz (redraws happen only on change).
    pub redraw_hz: f64,
    /// Show the camera view panel at start.
    pub camera_view: bool,
    /// Jog steps per motor, motor radians: fine and coarse.
    #[serde(deserialize_with = "arrays::exact")]
    pub jog_fine_rad: [f64; 3],
    #[serde(deserialize_with = "arrays::exact")]
    pub jog_coarse_rad: [f64; 3],
    /// Pixels the target moves per arrow key.
    pub target_step_px: f64,
    /// Colour depth of the camera image.
    pub camera_colors: CameraColors,
    /// Box drawing and bars in UTF-8, or ASCII only.
    pub glyphs: Glyphs,
}

/// `[console] camera_colors`: how many colours the camera image may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum CameraColors {
    /// 24-bit when `COLORTERM` says the terminal has it, else 256.
    #[default]
    #[serde(rename = "auto")]
    Auto,
    #[serde(rename = "truecolor")]
    TrueColor,
    #[serde(rename = "256")]
    Ansi256,
    #[serde(rename = "16")]
    Basic16,
}

/// `[console] glyphs`: which characters the console draws with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Glyphs {
    /// ASCII when the locale or `TERM` says the terminal has no UTF-8, or
    /// the terminal itself says so when asked (`tui::utf8_probe`).
    #[default]
    #[serde(rename = "auto")]
    Auto,
    #[serde(rename = "unicode")]
    Unicode,
    #[serde(rename = "ascii")]
    Ascii,
}

impl Default for ConsoleConfig {
    fn default() -> Self {
        Self {
            keymap: String::new(),
            redraw_hz: 15.0,
            camera_view: true,
            jog_fine_rad: [0.2, 0.2, 0.02],
            jog_coarse_rad: [1.0, 1.0, 0.1],
            target_step_px: 10.0,
            camera_colors: CameraColors::Auto,
            glyphs: Glyphs::Auto,
        }
    }
}
