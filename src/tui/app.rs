//! The console's state as a pure state machine: `update(Input) -> Vec<Command>`.
//!
//! No I/O, no clocks: the runtime turns [`Command`]s into motion and feeds
//! back [`RuntimeEvent`]s, tests drive it with plain values. The mode word
//! the operator sees is [`Mode`]:
//!
//! ```text
//! STOPPED (latched, reason) --reset+confirm--> DISARMED --arm--> IDLE (armed)
//! IDLE --jog--> JOG | --init--> INIT | --servo--> SERVO
//! INIT --ok--> IDLE | --error--> FAILED;  SERVO --reached--> DONE | --error--> FAILED
//! any mode --STOP--> STOPPED
//! ```

use std::collections::VecDeque;

pub use crate::runtime::api::{Command, RuntimeEvent, STARTUP_REASON};

use crate::config::{Config, LawName};
use crate::keymap::{Action, Keymap, Scope};
use crate::units::JointVector;

/// Lines of the event log kept for the log panel.
const LOG_CAPACITY: usize = 200;

/// What the console is doing, as the mode word shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    Stopped,
    Disarmed,
    Idle,
    Jog,
    Init,
    Servo,
    Done,
    Failed,
}

impl Mode {
    pub const ALL: [Mode; 8] = [
        Mode::Stopped,
        Mode::Disarmed,
        Mode::Idle,
        Mode::Jog,
        Mode::Init,
        Mode::Servo,
        Mode::Done,
        Mode::Failed,
    ];

    pub fn word(self) -> &'static str {
        match self {
            Mode::Stopped => "STOPPED",
            Mode::Disarmed => "DISARMED",
            Mode::Idle => "IDLE",
            Mode::Jog => "JOG",
            Mode::Init => "INIT",
            Mode::Servo => "SERVO",
            Mode::Done => "DONE",
            Mode::Failed => "FAILED",
        }
    }

    /// The keymap scope of this mode.
    pub fn scope(self) -> Scope {
        match self {
            Mode::Stopped => Scope::Stopped,
            Mode::Disarmed => Scope::Disarmed,
            Mode::Idle => Scope::Idle,
            Mode::Jog => Scope::Jog,
            Mode::Init => Scope::Init,
            Mode::Servo => Scope::Servo,
            Mode::Done => Scope::Done,
            Mode::Failed => Scope::Failed,
        }
    }

    /// Armed modes are the ones in which motion may be commanded.
    pub fn armed(self) -> bool {
        !matches!(self, Mode::Stopped | Mode::Disarmed)
    }
}

/// A yes/no question the operator must answer before anything else happens
/// (STOP still goes first).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Question {
    ResetStop,
    QuitArmed,
}

impl Question {
    pub fn text(self) -> &'static str {
        match self {
            Question::ResetStop => {
                "Clear the STOP latch? The console goes to DISARMED; arming is a separate step."
            }
            Question::QuitArmed => "The motors are armed. Stop them and quit?",
        }
    }
}

/// Either a key's action or a runtime report.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    Action(Action),
    Runtime(RuntimeEvent),
}

/// Settings the app needs from the config.
#[derive(Debug, Clone, PartialEq)]
pub struct AppSettings {
    pub jog_fine_rad: JointVector,
    pub jog_coarse_rad: JointVector,
    pub target_step_px: f64,
    pub image_size: [f64; 2],
    pub target_home: [f64; 2],
    /// The keys the event log names, from the live keymap.
    pub keys: KeyHints,
}

/// Keys the app names in its messages ("R then y to clear"), taken from the
/// live keymap so the messages cannot drift from what the keys do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyHints {
    pub reset: String,
    pub confirm: String,
    pub arm: String,
    pub servo: String,
}

impl Default for KeyHints {
    /// The keys of keymaps/default.toml (a test holds them to it).
    fn default() -> Self {
        Self {
            reset: "R".into(),
            confirm: "y".into(),
            arm: "a".into(),
            servo: "s".into(),
        }
    }
}

impl KeyHints {
    pub fn from_keymap(k: &Keymap) -> Self {
        let key = |scope, action| {
            k.key_for(scope, action)
                .map_or_else(|| "(unbound)".to_string(), |key| key.to_string())
        };
        Self {
            reset: key(Scope::Stopped, Action::ResetStop),
            confirm: key(Scope::Stopped, Action::Confirm),
            arm: key(Scope::Disarmed, Action::Arm),
            servo: key(Scope::Idle, Action::ServoToggle),
        }
    }
}

impl AppSettings {
    pub fn from_config(c: &Config) -> Self {
        Self {
            jog_fine_rad: JointVector::from(c.console.jog_fine_rad),
            jog_coarse_rad: JointVector::from(c.console.jog_coarse_rad),
            target_step_px: c.console.target_step_px,
            image_size: [f64::from(c.camera.width), f64::from(c.camera.height)],
            target_home: c.servo.target_px,
            keys: KeyHints::default(),
        }
    }
}

/// The console's state.
#[derive(Debug, Clone, PartialEq)]
pub struct App {
    pub mode: Mode,
    /// Why the latch is set (shown next to STOPPED), or the last failure.
    pub reason: String,
    pub question: Option<Question>,
    pub help: bool,
    pub law: LawName,
    pub target: [f64; 2],
    pub camera_view: bool,
    pub frozen: bool,
    pub recording: bool,
    pub coarse: bool,
    /// A Jacobian estimate exists (initialised and not discarded).
    pub jacobian_ready: bool,
    pub quit: bool,
    pub log: VecDeque<String>,
    pub settings: AppSettings,
}

impl App {
    /// The app with the default keymap's key names in its messages.
    pub fn new(config: &Config) -> Self {
        Self::with_keys(config, KeyHints::default())
    }

    /// The app naming `keys` in its messages.
    pub fn with_keys(config: &Config, keys: KeyHints) -> Self {
        let settings = AppSettings {
            keys,
            ..AppSettings::from_config(config)
        };
        let mut app = Self {
            mode: Mode::Stopped,
            reason: STARTUP_REASON.into(),
            question: None,
            help: false,
            law: config.servo.law,
            target: settings.target_home,
            camera_view: config.console.camera_view,
            frozen: false,
            recording: config.record.enabled,
            coarse: false,
            jacobian_ready: false,
            quit: false,
            log: VecDeque::new(),
            settings,
        };
        let k = &app.settings.keys;
        let hello = format!(
            "STOPPED: console started; {} then {} to clear, {} to arm",
            k.reset, k.confirm, k.arm
        );
        app.note(hello);
        app
    }

    /// Adds a line to the event log.
    pub fn note(&mut self, line: impl Into<String>) {
        if self.log.len() >= LOG_CAPACITY {
            self.log.pop_front();
        }
        self.log.push_back(line.into());
    }

    fn stop(&mut self, reason: &str) -> Vec<Command> {
        self.mode = Mode::Stopped;
        self.reason = reason.to_string();
        self.question = None;
        self.note(format!("STOP: {reason}"));
        vec![Command::Stop(reason.to_string())]
    }

    /// Applies one input.
    pub fn update(&mut self, input: Input) -> Vec<Command> {
        match input {
            Input::Action(a) => self.on_action(a),
            Input::Runtime(ev) => self.on_runtime(ev),
        }
    }

    fn on_runtime(&mut self, ev: RuntimeEvent) -> Vec<Command> {
        match ev {
            RuntimeEvent::Stopped(reason) => {
                if self.mode == Mode::Stopped {
                    self.note(format!("STOP (already latched): {reason}"));
                    Vec::new()
                } else {
                    // The runtime already tripped the latch; no command needed.
                    self.mode = Mode::Stopped;
                    self.reason = reason.clone();
                    self.question = None;
                    self.note(format!("STOP: {reason}"));
                    Vec::new()
                }
            }
            RuntimeEvent::JogDone => Vec::new(),
            RuntimeEvent::InitDone(Ok(())) => {
                if self.mode == Mode::Init {
                    self.mode = Mode::Idle;
                    self.jacobian_ready = true;
                    let line = format!(
                        "Jacobian initialised; {} starts servoing",
                        self.settings.keys.servo
                    );
                    self.note(line);
                }
                Vec::new()
            }
            RuntimeEvent::InitDone(Err(e)) => {
                if self.mode == Mode::Init {
                    self.mode = Mode::Failed;
                    self.reason = format!("init failed: {e}");
                    self.jacobian_ready = false;
                    self.note(self.reason.clone());
                }
                Vec::new()
            }
            RuntimeEvent::ServoReached => {
                if self.mode == Mode::Servo {
                    self.mode = Mode::Done;
                    self.note("target reached");
                }
                Vec::new()
            }
            RuntimeEvent::ServoFailed(e) => {
                if self.mode == Mode::Servo {
                    self.mode = Mode::Failed;
                    self.reason = format!("servo failed: {e}");
                    self.note(self.reason.clone());
                }
                Vec::new()
            }
            RuntimeEvent::Log(line) => {
                self.note(line);
                Vec::new()
            }
        }
    }

    fn on_action(&mut self, a: Action) -> Vec<Command> {
        // STOP first: before questions, popups and modes.
        if a == Action::Stop {
            return self.stop("operator STOP key");
        }
        if let Some(q) = self.question {
            return match a {
                Action::Confirm => {
                    self.question = None;
                    match q {
                        Question::ResetStop => {
                            if self.mode == Mode::Stopped {
                                self.mode = Mode::Disarmed;
                                self.reason.clear();
                                let line = format!(
                                    "STOP cleared; DISARMED ({} arms)",
                                    self.settings.keys.arm
                                );
                                self.note(line);
                                vec![Command::ClearStop]
                            } else {
                                Vec::new()
                            }
                        }
                        Question::QuitArmed => {
                            self.quit = true;
                            let mut cmds = self.stop("operator quit");
                            cmds.push(Command::Quit);
                            cmds
                        }
                    }
                }
                Action::Cancel | Action::Quit | Action::ResetStop => {
                    self.question = None;
                    Vec::new()
                }
                // Any other key leaves the question open.
                _ => Vec::new(),
            };
        }
        if self.help {
            // The help popup swallows keys; these close it.
            if matches!(a, Action::Help | Action::Cancel | Action::Quit) {
                self.help = false;
            }
            return Vec::new();
        }
        match a {
            Action::Stop | Action::None | Action::Confirm => Vec::new(),
            Action::Help => {
                self.help = true;
                Vec::new()
            }
            Action::Quit => {
                if self.mode.armed() {
                    self.question = Some(Question::QuitArmed);
                    Vec::new()
                } else {
                    self.quit = true;
                    vec![Command::Stop("operator quit".into()), Command::Quit]
                }
            }
            Action::ResetStop => {
                if self.mode == Mode::Stopped {
                    self.question = Some(Question::ResetStop);
                }
                Vec::new()
            }
            Action::Cancel => {
                if matches!(self.mode, Mode::Jog | Mode::Done | Mode::Failed) {
                    self.mode = Mode::Idle;
                }
                Vec::new()
            }
            Action::Arm => {
                if self.mode == Mode::Disarmed {
                    self.mode = Mode::Idle;
                    self.note("ARMED");
                    vec![Command::Arm]
                } else {
                    Vec::new()
                }
            }
            Action::Disarm => {
                if matches!(
                    self.mode,
                    Mode::Idle | Mode::Jog | Mode::Done | Mode::Failed
                ) {
                    self.mode = Mode::Disarmed;
                    self.note("DISARMED");
                    vec![Command::Disarm]
                } else {
                    Vec::new()
                }
            }
            Action::JogQ1Plus => self.jog(0, 1.0),
            Action::JogQ1Minus => self.jog(0, -1.0),
            Action::JogQ2Plus => self.jog(1, 1.0),
            Action::JogQ2Minus => self.jog(1, -1.0),
            Action::JogQ3Plus => self.jog(2, 1.0),
            Action::JogQ3Minus => self.jog(2, -1.0),
            Action::JogStepToggle => {
                self.coarse = !self.coarse;
                Vec::new()
            }
            Action::InitJacobian => {
                if matches!(self.mode, Mode::Idle | Mode::Done | Mode::Failed) {
                    self.mode = Mode::Init;
                    self.jacobian_ready = false;
                    self.note("initialising the Jacobian (each joint out and back)");
                    vec![Command::InitJacobian]
                } else {
                    Vec::new()
                }
            }
            Action::ServoToggle => match self.mode {
                Mode::Servo => {
                    self.mode = Mode::Idle;
                    self.note("servo paused");
                    vec![Command::ServoPause]
                }
                Mode::Idle | Mode::Done if self.jacobian_ready => {
                    self.mode = Mode::Servo;
                    self.note(format!("servo started ({})", self.law.paper_name()));
                    vec![Command::ServoStart(self.law)]
                }
                Mode::Idle | Mode::Done => {
                    self.note("initialise the Jacobian first");
                    Vec::new()
                }
                _ => Vec::new(),
            },
            Action::CycleLaw => {
                self.law = self.law.next();
                vec![Command::SetLaw(self.law)]
            }
            Action::TargetUp => self.move_target(0.0, -1.0),
            Action::TargetDown => self.move_target(0.0, 1.0),
            Action::TargetLeft => self.move_target(-1.0, 0.0),
            Action::TargetRight => self.move_target(1.0, 0.0),
            Action::TargetCenter => {
                self.target = self.settings.target_home;
                vec![Command::SetTarget(self.target)]
            }
            Action::ToggleCamera => {
                self.camera_view = !self.camera_view;
                Vec::new()
            }
            Action::FreezeDisplay => {
                self.frozen = !self.frozen;
                Vec::new()
            }
            Action::RecordToggle => {
                self.recording = !self.recording;
                vec![Command::Record(self.recording)]
            }
        }
    }

    fn jog(&mut self, joint: usize, sign: f64) -> Vec<Command> {
        if !matches!(self.mode, Mode::Idle | Mode::Jog) {
            return Vec::new();
        }
        self.mode = Mode::Jog;
        let steps = if self.coarse {
            self.settings.jog_coarse_rad
        } else {
            self.settings.jog_fine_rad
        };
        let mut dq = JointVector::zeros();
        dq[joint] = sign * steps[joint];
        vec![Command::Jog(dq)]
    }

    fn move_target(&mut self, du: f64, dv: f64) -> Vec<Command> {
        let s = self.settings.target_step_px;
        let [w, h] = self.settings.image_size;
        self.target = [
            (self.target[0] + du * s).clamp(0.0, w - 1.0),
            (self.target[1] + dv * s).clamp(0.0, h - 1.0),
        ];
        vec![Command::SetTarget(self.target)]
    }
}
