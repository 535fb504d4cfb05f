//! `ctrvs detect`: run a marker detector on images, folders or videos (one
//! JSON line per frame), or evaluate detectors on a labelled set (Table 1).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use opencv::core::{Mat, Vector};
use opencv::imgcodecs;
use opencv::prelude::*;
use serde_json::json;

use super::EXIT_BAD_INPUT;
use crate::config::{Config, DetectorMethod};
use crate::hw::{Camera, CameraError, OpenCvCamera};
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
    // OpenCV's own multi-line warnings (GStreamer, decoders) would bury our
    // one-line errors; every failure it reports reaches us as a Result.
    let _ = opencv::core::set_log_level(opencv::core::LogLevel::LOG_LEVEL_SILENT);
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
            eprintln!("ctrvs detect: {e:#}");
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
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut written = vec![0usize; methods.len()];
    let names: Vec<&str> = methods.iter().map(|m| vision::method_name(*m)).collect();
    let mut frames = 0usize;
    let mut on_frame = |o: &Outcome| -> Result<()> {
        if o.method == 0 {
            frames += 1;
            if frames.is_multiple_of(250) {
                eprintln!("ctrvs detect: {frames} frames evaluated");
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
        let path = dir.join(format!("{}_{}.png", names[o.method], o.sample.name));
        write_png(&path, &img)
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
        let samples = dataset::labelled_dir(dir).map_err(|e| BadInput(format!("{e:#}")))?;
        dataset::evaluate(samples, &mut detectors, &mut on_frame)?
    };
    print_results(&methods, &results, args.json);
    Ok(ExitCode::SUCCESS)
}

fn print_results(methods: &[DetectorMethod], results: &[MethodResult], as_json: bool) {
    if as_json {
        for r in results {
            let (median, p95) = r.median_p95_ms();
            println!(
                "{}",
                json!({"method": r.method, "success_pct": r.success_pct(), "median_ms": median,
                       "p95_ms": p95, "n": r.n, "errors": r.errors})
            );
        }
        return;
    }
    println!(
        "{:<20} {:>9} {:>10} {:>8} {:>6}   {:>13} {:>13}",
        "method", "success %", "median ms", "p95 ms", "n", "paper success", "paper s/frame"
    );
    for (m, r) in methods.iter().zip(results) {
        let (median, p95) = r.median_p95_ms();
        let (ps, pt) = paper_row(*m);
        println!(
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
    if cfg!(debug_assertions) {
        println!("(times from a debug build; see docs/vision.md for release benchmarks)");
    }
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
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot read folder {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && is_image(f))
                .collect();
            files.sort();
            if files.is_empty() {
                bail!(BadInput(format!("{}: folder holds no images", p.display())));
            }
            inputs.extend(files.into_iter().map(Input::Image));
        } else if p.is_file() {
            inputs.push(if is_image(p) {
                Input::Image(p.clone())
            } else {
                Input::Video(p.clone())
            });
        } else {
            bail!(BadInput(format!("{}: no such file or folder", p.display())));
        }
    }
    Ok(inputs)
}

fn run_frames(config: &Config, args: &DetectArgs) -> Result<ExitCode> {
    let method = match args.method.as_deref() {
        Some("all") => bail!(BadInput("--method all needs --eval".into())),
        Some(name) => parse_method(name)?,
        None => config.detector.method,
    };
    let inputs = expand(&args.paths)?;
    if let Some(dir) = &args.overlay {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut failures = 0usize;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    // Independent images are searched in full; videos use the tracked mode.
    let mut still = vision::detector_for(method, &config.detector, false);
    for input in inputs {
        match input {
            Input::Image(path) => {
                let name = path.display().to_string();
                let image = imgcodecs::imread(&path, imgcodecs::IMREAD_UNCHANGED)?;
                if image.empty() {
                    failures += 1;
                    writeln!(
                        out,
                        "{}",
                        json!({"frame": name, "error": "not a readable image"})
                    )?;
                    continue;
                }
                let stem = path
                    .file_stem()
                    .map_or("frame".into(), |s| s.to_string_lossy());
                failures += detect_one(
                    still.as_mut(),
                    &image,
                    json!(name),
                    args,
                    &format!("{stem}"),
                    &mut out,
                )?;
            }
            Input::Video(path) => {
                let mut camera = OpenCvCamera::open_file(&path)
                    .map_err(|e| BadInput(format!("{e} (not an image either)")))?;
                let mut tracked = vision::detector_for(method, &config.detector, true);
                let stem = path
                    .file_stem()
                    .map_or("video".into(), |s| s.to_string_lossy().to_string());
                loop {
                    let frame = match camera.grab() {
                        Ok(Some(f)) => f,
                        Ok(None) => continue,
                        Err(CameraError::EndOfStream) => break,
                        Err(e) => bail!("{e}"),
                    };
                    failures += detect_one(
                        tracked.as_mut(),
                        &frame.image,
                        json!({"video": path.display().to_string(), "index": frame.index}),
                        args,
                        &format!("{stem}_{:06}", frame.index),
                        &mut out,
                    )?;
                }
            }
        }
    }
    Ok(if failures == 0 {
        ExitCode::SUCCESS
    } else {
        eprintln!("ctrvs detect: {failures} frame(s) could not be processed");
        ExitCode::FAILURE
    })
}

/// Detects on one frame, prints its JSON line, writes its overlay; returns
/// 1 when the detector reported an error for this frame.
fn detect_one(
    det: &mut dyn Detector,
    image: &Mat,
    frame: serde_json::Value,
    args: &DetectArgs,
    stem: &str,
    out: &mut impl Write,
) -> Result<usize> {
    let start = Instant::now();
    let found = det.detect(image);
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let marker: Option<Marker> = match found {
        Ok(m) => m,
        Err(e) => {
            writeln!(
                out,
                "{}",
                json!({"frame": frame, "error": format!("{e:#}")})
            )?;
            return Ok(1);
        }
    };
    let line = match &marker {
        Some(m) => json!({"frame": frame, "found": true, "u": m.u, "v": m.v, "area": m.area,
                          "score": m.score, "ms": ms}),
        None => json!({"frame": frame, "found": false, "u": null, "v": null, "ms": ms}),
    };
    writeln!(out, "{line}")?;
    if let Some(dir) = &args.overlay {
        let img = overlay::annotate(image, marker.as_ref(), None, det.name())?;
        write_png(&dir.join(format!("{stem}.png")), &img)?;
    }
    Ok(0)
}

fn write_png(path: &Path, img: &Mat) -> Result<()> {
    let ok = imgcodecs::imwrite(path, img, &Vector::new())
        .with_context(|| format!("cannot write {}", path.display()))?;
    if !ok {
        bail!("OpenCV could not write {}", path.display());
    }
    Ok(())
}
