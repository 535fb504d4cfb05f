//! The run log: one CSV row per control step (the [`StepRecord`] fields plus
//! mode and law) and one row per event (STOP and its reason, arm, init
//! result), each flushed as it is written so that a crash, a pulled cable or
//! a SIGHUP loses nothing recorded so far (invariant 4).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};

use crate::locks::lock;
use crate::textfile::{DATA_MAX_BYTES, read_bounded};
use crate::trace::StepRecord;

/// The step columns, in file order (after kind, mode, law, event).
pub const STEP_COLUMNS: [&str; 25] = [
    "step",
    "t_s",
    "u",
    "v",
    "target_u",
    "target_v",
    "ref_u",
    "ref_v",
    "error_px",
    "dq1",
    "dq2",
    "dq3",
    "q1",
    "q2",
    "q3",
    "j11",
    "j12",
    "j13",
    "j21",
    "j22",
    "j23",
    "cond",
    "kappa",
    "pso_iterations",
    "detect_ms",
];

fn step_values(r: &StepRecord) -> [String; 25] {
    let f = |v: f64| format!("{v:.6}");
    [
        r.step.to_string(),
        f(r.t_s),
        f(r.u),
        f(r.v),
        f(r.target_u),
        f(r.target_v),
        f(r.ref_u),
        f(r.ref_v),
        f(r.error_px),
        f(r.dq1),
        f(r.dq2),
        f(r.dq3),
        f(r.q1),
        f(r.q2),
        f(r.q3),
        f(r.j11),
        f(r.j12),
        f(r.j13),
        f(r.j21),
        f(r.j22),
        f(r.j23),
        f(r.cond),
        f(r.kappa),
        r.pso_iterations.to_string(),
        f(r.detect_ms),
    ]
}

/// Text fields may not contain the separator or a line break.
fn clean(s: &str) -> String {
    s.replace([',', '\n', '\r'], ";")
}

/// A run log being written.
pub struct RunLog {
    out: BufWriter<File>,
    path: PathBuf,
    pub enabled: bool,
}

impl RunLog {
    /// Creates `dir/run-<stamp>.csv` and writes the header.
    pub fn create(dir: &Path, stamp: &str) -> Result<RunLog> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(format!("run-{stamp}.csv"));
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut log = RunLog::on_file(file, path);
        let header = format!("kind,mode,law,event,{}", STEP_COLUMNS.join(","));
        log.line(&header)?;
        Ok(log)
    }

    /// A run log writing to an open `file` (named `path`), without a
    /// header: for [`Self::create`], and for tests that need a file whose
    /// writes fail (`/dev/full`, as a full disk).
    pub fn on_file(file: File, path: PathBuf) -> RunLog {
        RunLog {
            out: BufWriter::new(file),
            path,
            enabled: true,
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn line(&mut self, text: &str) -> Result<()> {
        writeln!(self.out, "{text}")?;
        self.out.flush()?;
        Ok(())
    }

    /// One control step (skipped while recording is off).
    pub fn step(&mut self, mode: &str, law: &str, r: &StepRecord) -> Result<()> {
        if !self.enabled {
            return Ok(());
        }
        let text = format!(
            "step,{},{},,{}",
            clean(mode),
            clean(law),
            step_values(r).join(",")
        );
        self.line(&text)
    }

    /// An event; always written, even with recording off, because STOPs and
    /// their reasons are safety records.
    pub fn event(&mut self, t_s: f64, mode: &str, text: &str) -> Result<()> {
        let empty = vec![String::new(); STEP_COLUMNS.len() - 2];
        let line = format!(
            "event,{},,{},,{t_s:.6},{}",
            clean(mode),
            clean(text),
            empty.join(",")
        );
        self.line(&line)
    }
}

/// A run log read back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunFile {
    pub steps: Vec<StepRecord>,
    /// (mode, law) of each step row.
    pub step_modes: Vec<(String, String)>,
    /// (t_s, mode, text).
    pub events: Vec<(f64, String, String)>,
    /// What was left out of the file, and why (one line each).
    pub notes: Vec<String>,
}

/// Reads a run log; a malformed row is an error with its line number. The
/// file must be a regular file of at most [`DATA_MAX_BYTES`] (so `/dev/zero`
/// is one line, not a read until memory runs out).
impl RunFile {
    /// Servo steps per second while servoing: the steps between each
    /// "servo started" event and the "target reached" after it, over those
    /// spans' duration (0 without a finished servo run).
    pub fn servo_steps_per_s(&self) -> f64 {
        let mut spans = Vec::new();
        let mut start = None;
        for (t, _, text) in &self.events {
            if text.starts_with("servo started") {
                start = Some(*t);
            } else if text.starts_with("target reached")
                && let Some(s) = start.take()
            {
                spans.push((s, *t));
            }
        }
        let steps = self
            .steps
            .iter()
            .filter(|r| spans.iter().any(|(a, b)| r.t_s >= *a && r.t_s <= *b))
            .count();
        let time: f64 = spans.iter().map(|(a, b)| b - a).sum();
        if time > 0.0 { steps as f64 / time } else { 0.0 }
    }
}

pub fn read_run(path: &Path) -> Result<RunFile> {
    let text =
        read_bounded(path, DATA_MAX_BYTES).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    // Every row is written with its newline and flushed: a last line
    // without one was cut short (power lost, the process killed mid-write).
    // The rows before it are the record; the half row is left out, said.
    let (text, cut_note) = match text.rfind('\n') {
        Some(end) if !text.ends_with('\n') => {
            let n = text[..end].lines().count() + 1;
            let note = format!(
                "{}:{n}: the last row is cut short (the session ended while writing it); left out",
                path.display()
            );
            (&text[..=end], Some(note))
        }
        _ => (text.as_str(), None),
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    if header.first() != Some(&"kind") || header.len() != 4 + STEP_COLUMNS.len() {
        bail!(
            "{}: not a ctrvs run log (header must start with kind,mode,law,event)",
            path.display()
        );
    }
    let mut run = RunFile::default();
    for (i, line) in lines.enumerate() {
        let n = i + 2;
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            bail!(
                "{}:{n}: expected {} columns, found {}",
                path.display(),
                header.len(),
                cells.len()
            );
        }
        let num = |k: usize| -> Result<f64> {
            let c = cells[4 + k];
            c.parse::<f64>().with_context(|| {
                format!(
                    "{}:{n}: {}: not a number: {c:?}",
                    path.display(),
                    STEP_COLUMNS[k]
                )
            })
        };
        match cells[0] {
            "step" => {
                let r = StepRecord {
                    step: num(0)? as usize,
                    t_s: num(1)?,
                    u: num(2)?,
                    v: num(3)?,
                    target_u: num(4)?,
                    target_v: num(5)?,
                    ref_u: num(6)?,
                    ref_v: num(7)?,
                    error_px: num(8)?,
                    dq1: num(9)?,
                    dq2: num(10)?,
                    dq3: num(11)?,
                    q1: num(12)?,
                    q2: num(13)?,
                    q3: num(14)?,
                    j11: num(15)?,
                    j12: num(16)?,
                    j13: num(17)?,
                    j21: num(18)?,
                    j22: num(19)?,
                    j23: num(20)?,
                    cond: num(21)?,
                    kappa: num(22)?,
                    pso_iterations: num(23)? as usize,
                    detect_ms: num(24)?,
                };
                run.steps.push(r);
                run.step_modes
                    .push((cells[1].to_string(), cells[2].to_string()));
            }
            "event" => run
                .events
                .push((num(1)?, cells[1].to_string(), cells[3].to_string())),
            other => bail!("{}:{n}: unknown row kind {other:?}", path.display()),
        }
    }
    run.notes.extend(cut_note);
    Ok(run)
}

/// The run log shared by the tasks (absent when recording is disabled in the
/// config or the file could not be created).
#[derive(Clone)]
pub struct SharedLog {
    log: Arc<Mutex<Option<RunLog>>>,
    /// The first write error and the rows lost since: a full disk must not
    /// lose the record silently while the console still shows REC.
    failure: Arc<Mutex<Option<WriteFailure>>>,
    started: Instant,
}

/// Rows the run log could not write.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteFailure {
    /// The first error, one line.
    pub error: String,
    pub lost_rows: u64,
}

impl SharedLog {
    pub fn none() -> Self {
        Self::new(None)
    }

    pub fn new(log: Option<RunLog>) -> Self {
        Self {
            log: Arc::new(Mutex::new(log)),
            failure: Arc::new(Mutex::new(None)),
            started: Instant::now(),
        }
    }

    /// Seconds since the runtime started.
    pub fn t_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    pub fn event(&self, mode: &str, text: &str) {
        let t = self.t_s();
        if let Some(l) = lock(&self.log).as_mut()
            && let Err(e) = l.event(t, mode, text)
        {
            self.lost(&e);
        }
    }

    pub fn step(&self, mode: &str, law: &str, r: &crate::trace::StepRecord) {
        if let Some(l) = lock(&self.log).as_mut()
            && let Err(e) = l.step(mode, law, r)
        {
            self.lost(&e);
        }
    }

    fn lost(&self, e: &anyhow::Error) {
        let mut failure = lock(&self.failure);
        match failure.as_mut() {
            Some(f) => f.lost_rows += 1,
            None => {
                tracing::error!("run log: {e:#}");
                *failure = Some(WriteFailure {
                    error: format!("{e:#}").replace('\n', " "),
                    lost_rows: 1,
                });
            }
        }
    }

    /// The write failure, if rows were lost.
    pub fn failure(&self) -> Option<WriteFailure> {
        lock(&self.failure).clone()
    }

    pub fn set_enabled(&self, on: bool) {
        if let Some(l) = lock(&self.log).as_mut() {
            l.enabled = on;
        }
    }

    pub fn path(&self) -> Option<String> {
        lock(&self.log)
            .as_ref()
            .map(|l| l.path().display().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(step: usize) -> StepRecord {
        StepRecord {
            step,
            t_s: 0.5,
            u: 1.0,
            v: 2.0,
            target_u: 320.0,
            target_v: 240.0,
            ref_u: 3.0,
            ref_v: 4.0,
            error_px: 5.0,
            dq1: 0.1,
            dq2: -0.1,
            dq3: 0.01,
            q1: 50.0,
            q2: 50.0,
            q3: 0.0,
            j11: 1.0,
            j12: 2.0,
            j13: 3.0,
            j21: 4.0,
            j22: 5.0,
            j23: 6.0,
            cond: 7.0,
            kappa: 0.5,
            pso_iterations: 3,
            detect_ms: 1.25,
        }
    }

    #[test]
    fn rows_are_on_disk_as_soon_as_written_and_read_back() {
        let dir = tempfile::tempdir().expect("tmp");
        let mut log = RunLog::create(dir.path(), "t").expect("create");
        log.event(0.0, "STOPPED", "STOP: key, with comma")
            .expect("event");
        log.step("SERVO", "jo-cn", &record(1)).expect("step");
        // No drop, no explicit flush: the file already holds both rows.
        let run = read_run(log.path()).expect("read");
        assert_eq!(run.steps, vec![record(1)]);
        assert_eq!(run.events[0].2, "STOP: key; with comma");
        assert_eq!(run.step_modes[0], ("SERVO".into(), "jo-cn".into()));
    }

    /// Invariant 4: a session that ended mid-row (power lost, killed) keeps
    /// every whole row readable; only the half row is left out, and said.
    /// Until 2026-12-24 `ctrvs report` refused the whole file for it.
    #[test]
    fn invariant_4_a_run_log_cut_mid_row_keeps_its_whole_rows() {
        let dir = tempfile::tempdir().expect("tmp");
        let mut log = RunLog::create(dir.path(), "t").expect("create");
        log.step("SERVO", "jo-cn", &record(1)).expect("step");
        log.step("SERVO", "jo-cn", &record(2)).expect("step");
        let text = std::fs::read_to_string(log.path()).expect("text");
        let cut = dir.path().join("cut.csv");
        std::fs::write(&cut, &text[..text.len() - 9]).expect("write");
        let run = read_run(&cut).expect("the whole rows");
        assert_eq!(run.steps, vec![record(1)]);
        assert_eq!(run.notes.len(), 1, "{:?}", run.notes);
        assert!(
            run.notes[0].contains(":3: the last row is cut short"),
            "{:?}",
            run.notes
        );
        // A bad row that is not the last, cut one is still an error.
        let lines: Vec<&str> = text.lines().collect();
        let bad = format!("{}\n{},oops\n{}\n", lines[0], lines[1], lines[2]);
        std::fs::write(&cut, bad).expect("write");
        assert!(read_run(&cut).is_err(), "a malformed middle row");
        let whole = read_run(log.path()).expect("whole");
        assert!(whole.notes.is_empty());
    }

    #[test]
    fn devices_and_missing_files_are_one_line_naming_the_path() {
        let e = read_run(Path::new("/dev/zero")).expect_err("device");
        assert_eq!(format!("{e:#}"), "/dev/zero: not a regular file");
        let e = read_run(Path::new("/no/such/run.csv")).expect_err("missing");
        assert!(format!("{e:#}").starts_with("/no/such/run.csv: cannot read: "));
    }

    #[test]
    fn a_full_disk_is_reported_with_the_rows_it_lost() {
        // /dev/full answers every write with ENOSPC, as a full disk does.
        let Ok(file) = File::options().write(true).open("/dev/full") else {
            panic!("/dev/full is needed for this test");
        };
        let log = SharedLog::new(Some(RunLog::on_file(file, "/dev/full".into())));
        assert_eq!(log.failure(), None);
        log.event("IDLE", "armed");
        log.step("SERVO", "mfvs", &record(0));
        log.step("SERVO", "mfvs", &record(1));
        let Some(f) = log.failure() else {
            panic!("no failure reported");
        };
        assert_eq!(f.lost_rows, 3);
        assert!(f.error.contains("No space left"), "{}", f.error);
    }

    #[test]
    fn recording_off_skips_steps_but_keeps_events() {
        let dir = tempfile::tempdir().expect("tmp");
        let mut log = RunLog::create(dir.path(), "t").expect("create");
        log.enabled = false;
        log.step("SERVO", "mfvs", &record(1)).expect("step");
        log.event(1.0, "STOPPED", "STOP").expect("event");
        let run = read_run(log.path()).expect("read");
        assert!(run.steps.is_empty());
        assert_eq!(run.events.len(), 1);
    }
}
