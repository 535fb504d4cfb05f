//! `ctrvs detect` as a user runs it.

use std::process::Command;

use ctrvs::commands::render::write_frames;
use ctrvs::config::Config;

fn ctrvs() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ctrvs"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[test]
fn detects_on_a_folder_with_json_lines_and_overlays() {
    let dir = tempfile::tempdir().expect("tmp");
    write_frames(&Config::default(), dir.path(), 5, 21).expect("render");
    let overlays = dir.path().join("overlays");
    let out = ctrvs()
        .arg("detect")
        .arg(dir.path())
        .arg("--overlay")
        .arg(&overlays)
        .output()
        .expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(lines.len(), 5);
    for l in &lines {
        assert!(l["frame"].as_str().expect("frame").ends_with(".png"));
        assert!(l["found"].is_boolean());
        assert!(l["ms"].as_f64().expect("ms") >= 0.0);
        if l["found"] == true {
            assert!(l["u"].is_f64() && l["v"].is_f64());
        } else {
            assert!(l["u"].is_null());
        }
    }
    assert_eq!(std::fs::read_dir(&overlays).expect("overlays").count(), 5);
}

#[test]
fn eval_synthetic_json_gives_one_line_per_method() {
    let out = ctrvs()
        .args([
            "detect",
            "--eval",
            "synthetic",
            "--n",
            "6",
            "--seed",
            "3",
            "--method",
            "all",
            "--json",
        ])
        .output()
        .expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let methods: Vec<String> = text
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("json");
            assert_eq!(v["n"], 6);
            assert!(v["success_pct"].is_f64() && v["median_ms"].is_f64() && v["p95_ms"].is_f64());
            v["method"].as_str().expect("method").to_string()
        })
        .collect();
    assert_eq!(methods, ["intensity", "mr", "bd", "intensity-gradient"]);
}

#[test]
fn eval_table_shows_the_paper_beside_ours() {
    let out = ctrvs()
        .args(["detect", "--eval", "synthetic", "--n", "4"])
        .output()
        .expect("run");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("paper success"), "{text}");
    assert!(text.contains("99.61%"), "{text}");
}

fn one_line_error(args: &[&str], needle: &str) {
    let out = ctrvs().args(args).output().expect("run");
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(needle), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
}

#[test]
fn bad_input_is_a_one_line_error_with_exit_code_2() {
    one_line_error(&["detect", "/no/such/file.png"], "no such file or folder");
    one_line_error(&["detect"], "give image files");
    one_line_error(
        &["detect", "--method", "sobel", "Cargo.toml"],
        "unknown method \"sobel\": expected intensity-gradient, intensity, mr, bd or all",
    );
    one_line_error(
        &["detect", "--eval", "synthetic", "--method", "x"],
        "unknown method",
    );
    one_line_error(
        &["detect", "--method", "all", "Cargo.toml"],
        "--method all needs --eval",
    );
    one_line_error(&["detect", "--eval", "/no/such/dir"], "not a folder");
    one_line_error(
        &["detect", "--eval", "synthetic", "Cargo.toml"],
        "--eval takes no PATH",
    );
    one_line_error(
        &["detect", "--eval", "synthetic", "--n", "0"],
        "--n must be at least 1",
    );
}

#[test]
fn a_folder_of_subfolders_says_they_are_not_searched() {
    let dir = tempfile::tempdir().expect("tmp");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(dir.path().join("corpus/pale")).expect("mkdir");
    std::fs::create_dir_all(dir.path().join("corpus/red")).expect("mkdir");
    std::fs::create_dir_all(&empty).expect("mkdir");
    let corpus = dir.path().join("corpus");
    let arg = |p: &std::path::Path| p.to_str().unwrap_or_default().to_string();
    one_line_error(
        &["detect", &arg(&corpus)],
        "folder holds no images (its 2 subfolders are not searched: name them, e.g.",
    );
    let out = ctrvs()
        .args(["detect", &arg(&empty)])
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.trim_end().ends_with("folder holds no images"), "{err}");
}

#[test]
fn a_file_that_is_neither_image_nor_video_is_an_error() {
    // GStreamer may print its own complaints before ours (outside OpenCV's
    // log control); our error is the last line, and one line.
    let out = ctrvs()
        .args(["detect", "Cargo.toml"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    let last = err.trim_end().lines().last().unwrap_or_default();
    assert!(
        last.starts_with("ctrvs detect: ") && last.contains("not a readable video"),
        "{err}"
    );
}

#[test]
fn a_video_cut_in_its_header_is_one_line() {
    // OpenCV's AVI reader prints its own complaint to standard error as it
    // opens such a file; ours is the only line.
    let dir = tempfile::tempdir().expect("tmp");
    let cut = crate::support::avi_cut_in_its_header(dir.path());
    let out = ctrvs().arg("detect").arg(&cut).output().expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("cut.avi: not a readable video"), "{err}");
}

#[test]
fn detects_on_a_video_file_with_the_tracked_mode() {
    use opencv::core::Size;
    use opencv::prelude::*;
    use opencv::videoio::VideoWriter;

    use ctrvs::sim::{MarkerView, RenderStyle, Renderer};

    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("clip.avi");
    let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').expect("fourcc");
    let mut writer =
        VideoWriter::new(&path, fourcc, 10.0, Size::new(720, 576), true).expect("writer");
    assert!(
        writer.is_opened().expect("opened"),
        "no MJPG writer in this OpenCV"
    );
    let mut r = Renderer::new(720, 576, 4, RenderStyle::default());
    for k in 0..8u32 {
        let view = MarkerView {
            pixel: Some((200.0 + 10.0 * f64::from(k), 300.0)),
            depth_mm: 120.0,
            radius_px: 7.0,
            visible: true,
        };
        let (img, _) = r.render(&view, u64::from(k)).expect("render");
        writer.write(&img).expect("write");
    }
    writer.release().expect("release");
    let out = ctrvs().arg("detect").arg(&path).output().expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(lines.len(), 8);
    for (k, l) in lines.iter().enumerate() {
        assert_eq!(l["frame"]["index"], k);
        assert_eq!(l["found"], true, "{l}");
        let u = l["u"].as_f64().expect("u");
        assert!((u - (200.0 + 10.0 * k as f64)).abs() < 2.0, "{l}");
    }
}

/// `ctrvs detect DIR | head -1`: the reader closes the pipe after one line;
/// the command stops quietly with exit 0 instead of an error line.
#[test]
fn a_reader_that_stops_early_ends_the_output_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let dir = tempfile::tempdir().expect("tmp");
    write_frames(&Config::default(), dir.path(), 40, 22).expect("render");
    let mut child = ctrvs()
        .arg("detect")
        .arg(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run");
    let mut first = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut first)
        .expect("a line");
    // The reader is dropped here: later writes meet a closed pipe.
    let out = child.wait_with_output().expect("exit");
    assert!(first.starts_with('{'), "{first}");
    assert!(out.status.success(), "{:?}", out.status);
    assert_eq!(String::from_utf8_lossy(&out.stderr), "");
}
