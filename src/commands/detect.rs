//! `ctrvs detect`: run a marker detector on images, folders or videos (one
//! JSON line per frame), or evaluate detectors on a labelled set (Table 1).

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use opencv::core::{Mat, Vector};
use opencv::imgcodecs;
use serde_json::json;

use super::EXIT_BAD_INPUT;
use crate::config::{Config, DetectorMethod};
use crate::hw::camera::silence_opencv_logs;
use crate::hw::{Camera, CameraError, OpenCvCamera};
use crate::image_file::{one_line, read_image};
use crate::outfile::{file_name_part, prepare_out_dir, write_output};
use crate::vision::dataset::{self, MethodResult, Outcome};
use crate::vision::{self, ALL_METHODS, Detector, Marker, overlay};

/// Options of `ctrvs detect`, as parsed by clap.
#[derive(Debug, Clone)]
pub struct DetectArgs {
    pub paths: Vec<PathBuf>,
    pub method: Option<String>,
    pub overlay: Option<PathBuf>,
    pub eval: Option<String>,
    pub n: u64,
    pub seed: u64,
    pub json: bool,
}

/// Table 1 of the paper: (method, success %, s/frame).
const PAPER: [(DetectorMethod, f64, f64); 4] = [
    (DetectorMethod::Intensity, 94.63, 0.018),
    (DetectorMethod::Mr, 92.81, 0.017),
    (DetectorMethod::Bd, 96.06, 0.020),
    (DetectorMethod::IntensityGradient, 99.61, 0.022),
];

/// At most this many failure overlays per method in `--eval --overlay`.
const MAX_FAILURE_OVERLAYS: usize = 60;

const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "webp"];

pub fn run(config: &Config, args: &DetectArgs) -> ExitCode {
    silence_opencv_logs();
    let result = match (&args.eval, args.paths.is_empty()) {
        (Some(_), false) => Err(BadInput(
            "--eval takes no PATH arguments (give DIR or `synthetic` to --eval)".into(),
        )
        .into()),
        (Some(set), true) => run_eval(config, args, set),
        (None, true) => Err(BadInput(
            "give image files, folders or video files, or --eval DIR|synthetic".into(),
        )
        .into()),
        (None, false) => run_frames(config, args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            crate::stdio::errln!("ctrvs detect: {e:#}");
            if e.downcast_ref::<BadInput>().is_some() {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// An error in the command line or its files (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

fn parse_method(name: &str) -> Result<DetectorMethod> {
    ALL_METHODS
        .into_iter()
        .find(|m| vision::method_name(*m) == name)
        .ok_or_else(|| {
            BadInput(format!(
                "unknown method {name:?}: expected intensity-gradient, intensity, mr, bd or all"
            ))
            .into()
        })
}

fn paper_row(method: DetectorMethod) -> (f64, f64) {
    PAPER
        .iter()
        .find(|(m, _, _)| *m == method)
        .map_or((f64::NAN, f64::NAN), |(_, s, t)| (*s, *t))
}

fn run_eval(config: &Config, args: &DetectArgs, set: &str) -> Result<ExitCode> {
    let methods: Vec<DetectorMethod> = match args.method.as_deref() {
        Some("all") => ALL_METHODS.to_vec(),
        Some(name) => vec![parse_method(name)?],
        None => vec![config.detector.method],
    };
    let mut detectors: Vec<Box<dyn Detector + Send>> = methods
        .iter()
        .map(|m| vision::detector_for(*m, &config.detector, false))
        .collect();
    if let Some(dir) = &args.overlay {
        prepare_out_dir(dir).map_err(|e| BadInput(format!("--overlay {e}")))?;
    }
    let mut overlay_names = OverlayNames::default();
    let mut written = vec![0usize; methods.len()];
    let names: Vec<&str> = methods.iter().map(|m| vision::method_name(*m)).collect();
    let mut frames = 0usize;
    let mut on_frame = |o: &Outcome| -> Result<()> {
        if o.method == 0 {
            frames += 1;
            if frames.is_multiple_of(250) {
                crate::stdio::errln!("ctrvs detect: {frames} frames evaluated");
            }
        }
        let Some(dir) = &args.overlay else {
            return Ok(());
        };
        if o.success || written[o.method] >= MAX_FAILURE_OVERLAYS {
            return Ok(());
        }
        written[o.method] += 1;
        let truth = o.sample.truth.pixel.map(|(u, v)| {
            let r = o.sample.truth.radius_px.unwrap_or(5.0);
            (u, v, r)
        });
        let label = format!("{} FAIL {}", names[o.method], o.sample.name);
        let img = overlay::annotate(&o.sample.image, o.found, truth, &label)?;
        let name = overlay_names.claim(&format!("{}_{}", names[o.method], o.sample.name));
        write_png(&dir.join(name), &img)
    };
    let results = if set == "synthetic" {
        if args.n == 0 {
            bail!(BadInput("--n must be at least 1".into()));
        }
        let samples = dataset::synthetic(config, args.n, args.seed);
        dataset::evaluate(samples, &mut detectors, &mut on_frame)?
    } else {
        let dir = Path::new(set);
        if !dir.is_dir() {
            bail!(BadInput(format!(
                "--eval {set}: not a folder (give a folder with labels.csv, or `synthetic`)"
            )));
        }
        // A bad row or image of the set is bad input, found before the
        // first frame or when its image is read.
        let bad = |e: anyhow::Error| anyhow::Error::from(BadInput(format!("{e:#}")));
        let samples = dataset::labelled_dir(dir).map_err(bad)?;
        dataset::evaluate(
            samples.map(|s| s.map_err(bad)),
            &mut detectors,
            &mut on_frame,
        )?
    };
    print_results(&methods, &results, args.json);
    Ok(ExitCode::SUCCESS)
}

fn print_results(methods: &[DetectorMethod], results: &[MethodResult], as_json: bool) {
    if as_json {
        for r in results {
            let (median, p95) = r.median_p95_ms();
            crate::stdio::outln!(
                "{}",
                json!({"method": r.method, "success_pct": r.success_pct(), "median_ms": median,
                       "p95_ms": p95, "n": r.n, "errors": r.errors,
                       "abstained": r.abstained, "ok": r.counts.ok, "miss": r.counts.miss, "wrong": r.counts.wrong,
                       "false_pos": r.counts.false_pos, "true_neg": r.counts.true_neg,
                       "groups": r.by_group.iter().map(|(g, c)| json!({"group": g,
                           "n": c.n(), "success_pct": c.success_pct(), "ok": c.ok,
                           "miss": c.miss, "wrong": c.wrong, "false_pos": c.false_pos,
                           "true_neg": c.true_neg, "errors": c.errors})).collect::<Vec<_>>()})
            );
        }
        return;
    }
    crate::stdio::outln!(
        "{:<20} {:>9} {:>10} {:>8} {:>6}   {:>13} {:>13}",
        "method",
        "success %",
        "median ms",
        "p95 ms",
        "n",
        "paper success",
        "paper s/frame"
    );
    for (m, r) in methods.iter().zip(results) {
        let (median, p95) = r.median_p95_ms();
        let (ps, pt) = paper_row(*m);
        crate::stdio::outln!(
            "{:<20} {:>9.2} {:>10.3} {:>8.3} {:>6}   {:>12.2}% {:>13.3}",
            r.method,
            r.success_pct(),
            median,
            p95,
            r.n,
            ps,
            pt
        );
    }
    crate::stdio::outln!();
    crate::stdio::outln!(
        "{:<20} {:<16} {:>6} {:>9} {:>6} {:>6} {:>6} {:>6} {:>6}",
        "method",
        "group",
        "n",
        "success %",
        "ok",
        "miss",
        "wrong",
        "f.pos",
        "t.neg"
    );
    for r in results {
        let all = std::iter::once(("(all)", &r.counts));
        let groups = r.by_group.iter().map(|(g, c)| (g.as_str(), c));
        // A set without groups would only repeat the total.
        let rows: Vec<(&str, &dataset::Counts)> = if r.by_group.len() > 1 {
            all.chain(groups).collect()
        } else {
            all.collect()
        };
        for (g, c) in rows {
            let g = if g.is_empty() { "(top level)" } else { g };
            crate::stdio::outln!(
                "{:<20} {:<16} {:>6} {:>9.2} {:>6} {:>6} {:>6} {:>6} {:>6}",
                r.method,
                g,
                c.n(),
                c.success_pct(),
                c.ok,
                c.miss,
                c.wrong,
                c.false_pos,
                c.true_neg
            );
        }
    }
    if r_errors(results) > 0 {
        crate::stdio::outln!("(frames the detector refused count as failures and are in n only)");
    }
    if cfg!(debug_assertions) {
        crate::stdio::outln!(
            "(times from a debug build; see docs/vision.md for release benchmarks)"
        );
    }
}

fn r_errors(results: &[MethodResult]) -> usize {
    results.iter().map(|r| r.errors).sum()
}

/// One input of `ctrvs detect PATH...`.
enum Input {
    Image(PathBuf),
    Video(PathBuf),
}

fn expand(paths: &[PathBuf]) -> Result<Vec<Input>> {
    let is_image = |p: &Path| {
        p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
    };
    let mut inputs = Vec::new();
    for p in paths {
        if p.is_dir() {
            let entries: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| BadInput(format!("cannot read folder {}: {e}", p.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            let mut files: Vec<PathBuf> = entries
                .iter()
                .filter(|f| f.is_file() && is_image(f))
                .cloned()
                .collect();
            files.sort();
            if files.is_empty() {
                // A labelled corpus keeps its frames in subfolders (`--eval`
                // reads them through labels.csv); a folder is not searched
                // recursively, so say how to name them.
                let folders = entries.iter().filter(|f| f.is_dir()).count();
                let hint = match folders {
                    0 => String::new(),
                    1 => format!(
                        " (its subfolder is not searched: name it, e.g. {}/*/)",
                        p.display()
                    ),
                    n => format!(
                        " (its {n} subfolders are not searched: name them, e.g. {}/*/)",
                        p.display()
                    ),
                };
                bail!(BadInput(format!(
                    "{}: folder holds no images{hint}",
                    p.display()
                )));
            }
            inputs.extend(files.into_iter().map(Input::Image));
        } else if p.is_file() {
            inputs.push(if is_image(p) {
                Input::Image(p.clone())
            } else {
                Input::Video(p.clone())
            });
        } else if p.exists() {
            bail!(BadInput(format!(
                "{}: not a regular file or folder",
                p.display()
            )));
        } else {
            bail!(BadInput(format!("{}: no such file or folder", p.display())));
        }
    }
    Ok(inputs)
}

/// Overlay file names for one run: `NAME.overlay.png` with NAME made safe
/// ([`file_name_part`]) and kept whole (`a.png` and `a.jpg` do not share
/// one), and `-2`, `-3`... added when a name was already used in this run
/// (`d1/a.png` and `d2/a.png`).
#[derive(Default)]
struct OverlayNames(HashSet<String>);

impl OverlayNames {
    fn claim(&mut self, name: &str) -> String {
        let base = file_name_part(name);
        let mut candidate = base.clone();
        let mut k = 1;
        while !self.0.insert(candidate.clone()) {
            k += 1;
            candidate = format!("{base}-{k}");
        }
        format!("{candidate}.overlay.png")
    }
}

/// Frames that could not be processed: shown on stderr as one line at the
/// end (each also has its JSON line with `"error"` on stdout).
#[derive(Default)]
struct Failures {
    frames: usize,
    first: Vec<String>,
}

/// How many failures the summary line names.
const FAILURES_NAMED: usize = 3;

impl Failures {
    fn add(&mut self, what: &str, why: &str) {
        self.frames += 1;
        if self.first.len() < FAILURES_NAMED {
            self.first.push(format!("{what}: {why}"));
        }
    }

    fn summary(&self, total: usize) -> String {
        let more = self.frames - self.first.len();
        let tail = if more > 0 {
            format!("; and {more} more (see the \"error\" lines)")
        } else {
            String::new()
        };
        format!(
            "{} of {total} frame(s) could not be processed: {}{tail}",
            self.frames,
            self.first.join("; ")
        )
    }
}

/// State of one `ctrvs detect PATH...` run.
struct FrameRun<'a> {
    args: &'a DetectArgs,
    names: OverlayNames,
    failures: Failures,
    total: usize,
}

fn run_frames(config: &Config, args: &DetectArgs) -> Result<ExitCode> {
    let method = match args.method.as_deref() {
        Some("all") => bail!(BadInput("--method all needs --eval".into())),
        Some(name) => parse_method(name)?,
        None => config.detector.method,
    };
    let inputs = expand(&args.paths)?;
    if let Some(dir) = &args.overlay {
        prepare_out_dir(dir).map_err(|e| BadInput(format!("--overlay {e}")))?;
    }
    let mut run = FrameRun {
        args,
        names: OverlayNames::default(),
        failures: Failures::default(),
        total: 0,
    };
    // Independent images are searched in full; videos use the tracked mode.
    let mut still = vision::detector_for(method, &config.detector, false);
    for input in inputs {
        // The reader went away (`ctrvs detect DIR | head`): it has what it
        // wanted, so the run ends quietly.
        if crate::stdio::dropped() {
            break;
        }
        match input {
            Input::Image(path) => run.image(still.as_mut(), &path)?,
            Input::Video(path) => {
                let mut tracked = vision::detector_for(method, &config.detector, true);
                run.video(tracked.as_mut(), &path)?;
            }
        }
    }
    if run.failures.frames == 0 {
        return Ok(ExitCode::SUCCESS);
    }
    crate::stdio::errln!("ctrvs detect: {}", run.failures.summary(run.total));
    Ok(ExitCode::from(EXIT_BAD_INPUT))
}

impl FrameRun<'_> {
    /// One image file: a file that cannot be read is a failure of this
    /// frame, and the run goes on with the next.
    fn image(&mut self, det: &mut dyn Detector, path: &Path) -> Result<()> {
        let name = path.display().to_string();
        match read_image(path) {
            Ok(image) => {
                let file = path
                    .file_name()
                    .map_or("frame".into(), |s| s.to_string_lossy());
                self.detect_one(det, &image, json!(name), &name, &file)
            }
            Err(e) => self.fail(json!(name), &name, &e.to_string()),
        }
    }

    /// Every frame of a video file; a file that cannot be opened, or a read
    /// error part-way, is a failure and the run goes on with the next input.
    fn video(&mut self, det: &mut dyn Detector, path: &Path) -> Result<()> {
        let name = path.display().to_string();
        let mut camera = match OpenCvCamera::open_file(path) {
            Ok(c) => c,
            Err(e) => {
                let why = format!("{} (not an image either)", camera_reason(&e, &name));
                return self.fail(json!(name), &name, &why);
            }
        };
        let file = path
            .file_name()
            .map_or("video".into(), |s| s.to_string_lossy());
        while !crate::stdio::dropped() {
            let frame = match camera.grab() {
                Ok(Some(f)) => f,
                Ok(None) => continue,
                Err(CameraError::EndOfStream) => return Ok(()),
                Err(e) => return self.fail(json!(name), &name, &camera_reason(&e, &name)),
            };
            let id = json!({"video": name, "index": frame.index});
            let what = format!("{name} frame {}", frame.index);
            let overlay = format!("{file}_{:06}", frame.index);
            self.detect_one(det, &frame.image, id, &what, &overlay)?;
        }
        Ok(())
    }

    /// Detects on one frame, prints its JSON line, writes its overlay.
    fn detect_one(
        &mut self,
        det: &mut dyn Detector,
        image: &Mat,
        id: serde_json::Value,
        what: &str,
        overlay_name: &str,
    ) -> Result<()> {
        let start = Instant::now();
        let found = det.detect(image);
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let marker: Option<Marker> = match found {
            Ok(m) => m,
            Err(e) => return self.fail(id, what, &format!("{e:#}")),
        };
        self.total += 1;
        let line = match &marker {
            Some(m) => json!({"frame": id, "found": true, "u": m.u, "v": m.v, "area": m.area,
                              "score": m.score, "ms": ms}),
            None => match det.abstention() {
                Some(why) => json!({"frame": id, "found": false, "u": null, "v": null,
                                    "ms": ms, "abstained": why}),
                None => json!({"frame": id, "found": false, "u": null, "v": null, "ms": ms}),
            },
        };
        crate::stdio::outln!("{line}");
        if let Some(dir) = &self.args.overlay {
            let img = overlay::annotate(image, marker.as_ref(), None, det.name())?;
            write_png(&dir.join(self.names.claim(overlay_name)), &img)?;
        }
        Ok(())
    }

    /// Records a frame that could not be processed and prints its JSON line.
    fn fail(&mut self, id: serde_json::Value, what: &str, why: &str) -> Result<()> {
        let why = one_line(why);
        self.total += 1;
        self.failures.add(what, &why);
        crate::stdio::outln!("{}", json!({"frame": id, "error": why}));
        Ok(())
    }
}

/// A camera error without the "camera: NAME: " prefix (the caller names the
/// file itself).
fn camera_reason(e: &CameraError, name: &str) -> String {
    let text = e.to_string();
    let prefix = format!("camera: {name}: ");
    text.strip_prefix(&prefix).unwrap_or(&text).to_string()
}

/// Writes an overlay; an error names the path.
fn write_png(path: &Path, img: &Mat) -> Result<()> {
    let mut bytes = Vector::<u8>::new();
    let ok = imgcodecs::imencode(".png", img, &mut bytes, &Vector::new())
        .with_context(|| format!("cannot encode {}", path.display()))?;
    if !ok {
        bail!("OpenCV could not encode {}", path.display());
    }
    write_output(path, bytes.as_slice())
}
