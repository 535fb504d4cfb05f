//! Mock hardware: `Motors` and `Camera` implemented over the simulated
//! plant, with switches to inject faults (stuck joint, dropped frames, marker
//! lost, link delay, link down) and a timestamped log of what the motors
//! were told, so tests can measure stop latency.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use opencv::core::Mat;

use super::camera::{Camera, CameraError, Frame};
use super::motors::{Homing, MotorError, MotorState, MotorStatus, Motors, Stopper};
use crate::config::Config;
use crate::sim::{MarkerView, Plant, RenderStyle, Renderer};
use crate::units::JointVector;

/// Most recent motor events kept in the log.
const EVENT_LOG_CAPACITY: usize = 10_000;

/// Faults to inject; change them at any time through [`MockRig::faults`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultPlan {
    /// This joint's motor turns, but the joint does not move.
    pub stuck_joint: Option<usize>,
    /// Every n-th frame is dropped (0 = none).
    pub drop_every_n_frames: u64,
    /// The marker vanishes from the view.
    pub marker_lost: bool,
    /// Every motor call takes this long.
    pub link_delay: Duration,
    /// Every motor call fails as if the cable were pulled.
    pub link_down: bool,
    /// The camera goes on delivering the last image it grabbed before this
    /// was set (an endoscope processor's freeze button, a capture card
    /// repeating its last frame when the video signal drops).
    pub frozen_camera: bool,
}

/// What the mock motors were told, with when.
#[derive(Debug, Clone, PartialEq)]
pub enum MotorEventKind {
    Move(JointVector),
    Stop,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MotorEvent {
    pub at: Instant,
    pub kind: MotorEventKind,
}

type Shared<T> = Arc<Mutex<T>>;

use crate::locks::lock;

/// Handles shared by the mock motors, the mock camera and the test or study
/// that built them.
#[derive(Clone)]
pub struct MockRig {
    plant: Shared<Plant>,
    faults: Shared<FaultPlan>,
    events: Shared<VecDeque<MotorEvent>>,
}

impl MockRig {
    pub fn new(config: &Config) -> Self {
        Self {
            plant: Arc::new(Mutex::new(Plant::new(config))),
            faults: Arc::new(Mutex::new(FaultPlan::default())),
            events: Arc::new(Mutex::new(VecDeque::new())),
        }
    }

    /// Motors over this rig's plant.
    pub fn motors(&self) -> MockMotors {
        MockMotors {
            rig: self.clone(),
            stalled_rad: JointVector::zeros(),
        }
    }

    /// A camera that renders synthetic frames with `style` (on the
    /// photograph `camera.tissue_photo` names, if any: the error is its
    /// one-line reason).
    pub fn camera(&self, config: &Config, style: RenderStyle) -> Result<MockCamera, String> {
        let renderer = Renderer::for_camera(&config.camera, config.plant.seed, style)?;
        Ok(MockCamera {
            rig: self.clone(),
            renderer: Some(renderer),
            index: 0,
            dt_s: 1.0 / config.camera.fps,
            last_live: None,
        })
    }

    /// A camera that only reports the projected marker (no images), for fast
    /// geometry-only studies.
    pub fn geometry_camera(&self, config: &Config) -> MockCamera {
        MockCamera {
            rig: self.clone(),
            renderer: None,
            index: 0,
            dt_s: 1.0 / config.camera.fps,
            last_live: None,
        }
    }

    /// The fault switches.
    pub fn faults(&self) -> MutexGuard<'_, FaultPlan> {
        lock(&self.faults)
    }

    /// The motor event log, oldest first.
    pub fn events(&self) -> Vec<MotorEvent> {
        lock(&self.events).iter().cloned().collect()
    }

    /// The plant, for test assertions and study set-up only; controllers
    /// must go through the traits.
    pub fn plant(&self) -> MutexGuard<'_, Plant> {
        lock(&self.plant)
    }

    fn log(&self, kind: MotorEventKind) {
        let mut events = lock(&self.events);
        if events.len() >= EVENT_LOG_CAPACITY {
            events.pop_front();
        }
        events.push_back(MotorEvent {
            at: Instant::now(),
            kind,
        });
    }

    fn link(&self) -> Result<(), MotorError> {
        let (delay, down) = {
            let f = self.faults();
            (f.link_delay, f.link_down)
        };
        if !delay.is_zero() {
            std::thread::sleep(delay);
        }
        if down {
            Err(MotorError::Link(
                "mock link is down (injected fault)".into(),
            ))
        } else {
            Ok(())
        }
    }
}

/// Mock motors: a commanded step happens at once on the plant.
pub struct MockMotors {
    rig: MockRig,
    /// Motion the motors think they made but a stuck joint did not.
    stalled_rad: JointVector,
}

impl Motors for MockMotors {
    fn start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError> {
        self.rig.link()?;
        self.rig.log(MotorEventKind::Move(*dq_rad));
        let mut applied = *dq_rad;
        if let Some(j) = self.rig.faults().stuck_joint.filter(|j| *j < 3) {
            self.stalled_rad[j] += applied[j];
            applied[j] = 0.0;
        }
        self.rig.plant().actuate(&applied);
        Ok(*dq_rad)
    }

    fn poll(&mut self) -> Result<MotorStatus, MotorError> {
        self.rig.link()?;
        let position = self.rig.plant().motor_position() + self.stalled_rad;
        Ok(MotorStatus {
            state: MotorState::Idle,
            position_rad: Some(position),
        })
    }

    fn stop(&mut self) -> Result<(), MotorError> {
        // Logged before the link check: the attempt to stop is what matters.
        self.rig.log(MotorEventKind::Stop);
        self.rig.link()
    }

    fn describe(&self) -> String {
        "mock".into()
    }

    fn is_real(&self) -> bool {
        false
    }

    /// The plant stops with the call: nothing is left to confirm.
    fn confirm_stopped(&mut self) -> Result<(), MotorError> {
        self.rig.link()
    }

    fn home(&mut self, _timeout: Duration) -> Result<Homing, MotorError> {
        Ok(Homing::NotApplicable(
            "mock: no homing switches; motor zero is the plant start".into(),
        ))
    }

    /// Like a real controller's real-time stop byte: logged at once, no
    /// link delay (a stop byte does not wait for a reply).
    fn stopper(&self) -> Option<Stopper> {
        let rig = self.rig.clone();
        Some(Arc::new(move || {
            rig.log(MotorEventKind::Stop);
            if rig.faults().link_down {
                Err(MotorError::Link(
                    "mock link is down (injected fault)".into(),
                ))
            } else {
                Ok(())
            }
        }))
    }
}

/// Mock camera: each grab advances simulated time by one frame period.
pub struct MockCamera {
    rig: MockRig,
    renderer: Option<Renderer>,
    index: u64,
    dt_s: f64,
    /// What the last live frame showed, which a frozen camera shows again.
    last_live: Option<Shown>,
}

/// What a frame showed. Rendering is a pure function of it, so a frozen
/// camera draws it again byte for byte, instead of every live frame being
/// copied for a fault that is rare.
#[derive(Debug, Clone, Copy)]
struct Shown {
    view: MarkerView,
    sim_marker: Option<(f64, f64)>,
    index: u64,
}

impl MockCamera {
    /// The frame numbered `index` that shows `shown`.
    fn frame(&mut self, shown: Shown, index: u64) -> Result<Frame, CameraError> {
        let Shown {
            view, sim_marker, ..
        } = shown;
        let (image, truth) = match self.renderer.as_mut() {
            Some(r) => {
                let (image, truth) = r
                    .render(&view, shown.index)
                    .map_err(|e| CameraError::Device(e.message))?;
                (image, Some(truth))
            }
            None => {
                let (u, v) = view.pixel.unwrap_or((f64::NAN, f64::NAN));
                (
                    Mat::default(),
                    Some(crate::sim::GroundTruth {
                        u,
                        v,
                        visible: view.visible,
                        radius_px: view.radius_px,
                    }),
                )
            }
        };
        Ok(Frame {
            image,
            index,
            truth,
            sim_marker,
        })
    }
}

impl Camera for MockCamera {
    fn grab(&mut self) -> Result<Option<Frame>, CameraError> {
        let index = self.index;
        self.index += 1;
        let (drop_every, marker_lost, frozen) = {
            let f = self.rig.faults();
            (f.drop_every_n_frames, f.marker_lost, f.frozen_camera)
        };
        if frozen && let Some(shown) = self.last_live {
            return self.frame(shown, index).map(Some);
        }
        let (mut view, mut sim_marker) = {
            let mut plant = self.rig.plant();
            plant.advance_time(self.dt_s);
            (plant.view(), plant.noisy_observation())
        };
        if drop_every > 0 && index % drop_every == drop_every - 1 {
            return Ok(None);
        }
        if marker_lost {
            view.pixel = None;
            view.visible = false;
            sim_marker = None;
        }
        let shown = Shown {
            view,
            sim_marker,
            index,
        };
        self.last_live = Some(shown);
        self.frame(shown, index).map(Some)
    }

    fn describe(&self) -> String {
        if self.renderer.is_some() {
            "sim".into()
        } else {
            "sim (geometry only)".into()
        }
    }
}
