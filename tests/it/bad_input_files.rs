//! Issue 9, rows 9-13 and the smaller file cases: bad files given to
//! `detect`, `report`, `sim` and the console are one clear line naming the
//! file, exit code 2, and never a panic, a hang or a debug dump.

use crate::support::{ctrvs, step_row};
use std::path::Path;
use std::process::{Command, Output};

use ctrvs::commands::render::write_frames;
use ctrvs::config::Config;
use ctrvs::record::RunLog;
use ctrvs::textfile::DATA_MAX_BYTES;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Exit code 2 and exactly one line on stderr containing every needle.
fn assert_one_line(out: &Output, needles: &[&str]) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

/// A PNG whose header says `w` x `h` (the pixel data is a few bytes).
fn crafted_png(w: u32, h: u32) -> Vec<u8> {
    fn chunk(out: &mut Vec<u8>, kind: &[u8], data: &[u8]) {
        out.extend((data.len() as u32).to_be_bytes());
        out.extend(kind);
        out.extend(data);
        // Decoders reject a bad CRC, but ours only reads the header; the
        // size check must come first either way.
        out.extend([0u8; 4]);
    }
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// A run log with one servo run of `law`.
fn run_log(dir: &Path, law: &str) -> std::path::PathBuf {
    let mut log = RunLog::create(dir, "t").expect("log");
    for k in 1..=4 {
        log.step("SERVO", law, &step_row(k, 400.0 - k as f64))
            .expect("step");
    }
    log.path().to_path_buf()
}

// Row 9: readers are bounded.

#[test]
fn report_of_a_device_or_a_huge_file_is_one_line() {
    assert_one_line(
        &ctrvs(&["report", "/dev/zero", "--out", "/tmp/unused"]),
        &["/dev/zero: not a regular file"],
    );
    let dir = tempfile::tempdir().expect("tmp");
    let huge = dir.path().join("huge.csv");
    // Sparse: no disk space, but the size says what it would read.
    let f = std::fs::File::create(&huge).expect("create");
    f.set_len(DATA_MAX_BYTES + 1).expect("set_len");
    assert_one_line(
        &ctrvs(&["report", s(&huge), "--out", s(&dir.path().join("o"))]),
        &["huge.csv: larger than"],
    );
}

#[test]
fn a_huge_labels_csv_is_one_line() {
    let dir = tempfile::tempdir().expect("tmp");
    let f = std::fs::File::create(dir.path().join("labels.csv")).expect("create");
    f.set_len(DATA_MAX_BYTES + 1).expect("set_len");
    assert_one_line(
        &ctrvs(&["detect", "--eval", s(dir.path())]),
        &["labels.csv: larger than"],
    );
}

// Row 10: file names from data are sanitised; output errors name the path.

#[test]
fn a_law_that_looks_like_a_path_stays_inside_the_output_folder() {
    let dir = tempfile::tempdir().expect("tmp");
    let log = run_log(dir.path(), "../../x/y");
    let out = dir.path().join("a/b/plots");
    let res = ctrvs(&["report", s(&log), "--out", s(&out)]);
    assert!(res.status.success(), "{}", stderr(&res));
    let names: Vec<String> = std::fs::read_dir(&out)
        .expect("plots")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 8, "{names:?}");
    assert!(
        names.contains(&"trajectory_01_.._.._x_y.png".to_string()),
        "{names:?}"
    );
    // Nothing was written next to or above the output folder.
    assert!(!dir.path().join("a/x").exists() && !dir.path().join("x").exists());
    assert_eq!(
        std::fs::read_dir(dir.path().join("a/b"))
            .expect("ls")
            .count(),
        1
    );
}

#[test]
fn a_plot_path_that_is_a_folder_is_one_line_naming_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let log = run_log(dir.path(), "mfvs");
    let out = dir.path().join("plots");
    let blocked = out.join("trajectory_01_mfvs.png");
    std::fs::create_dir_all(&blocked).expect("mkdir");
    let res = ctrvs(&["report", s(&log), "--out", s(&out)]);
    let err = stderr(&res);
    assert_eq!(res.status.code(), Some(1), "{err}");
    let last = err.trim_end().lines().last().unwrap_or_default();
    assert!(
        last.contains(&format!(
            "cannot write {}: is a directory",
            blocked.display()
        )),
        "{err}"
    );
    assert!(!err.contains("Error("), "a debug dump: {err}");
}

#[test]
fn report_and_sim_refuse_an_out_that_is_a_file_before_any_work() {
    let dir = tempfile::tempdir().expect("tmp");
    let log = run_log(dir.path(), "mfvs");
    let file = dir.path().join("taken");
    std::fs::write(&file, "x").expect("write");
    let shown = format!("{}: not a folder", file.display());
    assert_one_line(&ctrvs(&["report", s(&log), "--out", s(&file)]), &[&shown]);
    // The study's table goes to stdout before anything is written: an empty
    // stdout shows the refusal came before the study ran.
    let res = ctrvs(&[
        "sim",
        "--study",
        "noise",
        "--runs",
        "1",
        "--geometry-only",
        "--out",
        s(&file),
    ]);
    assert_one_line(&res, &["ctrvs sim: --out ", &shown]);
    assert!(
        res.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&res.stdout)
    );
}

// Row 11 and the smaller detect cases.

#[test]
fn a_huge_image_among_others_is_named_and_the_others_are_processed() {
    let dir = tempfile::tempdir().expect("tmp");
    write_frames(&Config::default(), dir.path(), 2, 4).expect("render");
    std::fs::write(dir.path().join("big.png"), crafted_png(40_000, 40_000)).expect("write");
    let res = ctrvs(&["detect", s(dir.path())]);
    assert_one_line(
        &res,
        &[
            "1 of 3 frame(s) could not be processed",
            "big.png: image of 40000 x 40000 pixels",
        ],
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&res.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(lines.len(), 3);
    assert!(
        lines[0]["error"]
            .as_str()
            .is_some_and(|e| e.contains("40000 x 40000"))
    );
    assert!(
        lines[1..].iter().all(|l| l["found"].is_boolean()),
        "{lines:?}"
    );
}

#[test]
fn overlays_of_a_png_and_a_jpg_of_the_same_name_are_both_kept() {
    let dir = tempfile::tempdir().expect("tmp");
    write_frames(&Config::default(), dir.path(), 1, 4).expect("render");
    let png = dir.path().join("frame_0000.png");
    std::fs::copy(&png, dir.path().join("frame_0000.jpg")).expect("copy");
    let overlays = dir.path().join("ov");
    let res = ctrvs(&[
        "detect",
        s(&png),
        s(&dir.path().join("frame_0000.jpg")),
        s(&png),
        "--overlay",
        s(&overlays),
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    let mut names: Vec<String> = std::fs::read_dir(&overlays)
        .expect("overlays")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "frame_0000.jpg.overlay.png",
            "frame_0000.png-2.overlay.png",
            "frame_0000.png.overlay.png"
        ]
    );
}

#[test]
fn detect_refuses_devices_and_unusable_overlay_folders_with_exit_2() {
    assert_one_line(
        &ctrvs(&["detect", "/dev/null"]),
        &["/dev/null: not a regular file"],
    );
    let dir = tempfile::tempdir().expect("tmp");
    write_frames(&Config::default(), dir.path(), 1, 4).expect("render");
    let file = dir.path().join("labels.csv");
    assert_one_line(
        &ctrvs(&["detect", s(dir.path()), "--overlay", s(&file)]),
        &["--overlay ", "labels.csv: not a folder"],
    );
    assert_one_line(
        &ctrvs(&["detect", "--eval", s(dir.path()), "--overlay", s(&file)]),
        &["labels.csv: not a folder"],
    );
}

// Row 13: labels.csv rows.

/// `detect --eval` on a rendered folder whose labels.csv is `text`.
fn eval_with_labels(text: &str) -> Output {
    let dir = tempfile::tempdir().expect("tmp");
    write_frames(&Config::default(), dir.path(), 2, 4).expect("render");
    std::fs::write(dir.path().join("labels.csv"), text).expect("labels");
    ctrvs(&["detect", "--eval", s(dir.path()), "--json"])
}

#[test]
fn bad_label_rows_are_one_line_naming_the_row() {
    for (row, needle) in [
        (
            "frame_0001.png,nan,nan",
            "labels.csv:3: bad u \"nan\": not a finite number",
        ),
        (
            "frame_0001.png,inf,-inf",
            "labels.csv:3: bad u \"inf\": not a finite number",
        ),
        (
            "frame_0001.png,-5,-5",
            "labels.csv:3: bad u \"-5\": outside the image (negative)",
        ),
        (
            "frame_0000.png,5,5",
            "labels.csv:3: frame_0000.png is labelled (5.0, 5.0) here but (10.0, 10.0) at line 2",
        ),
        (
            "frame_0000.png,10,10",
            "labels.csv:3: frame_0000.png is listed again (first at line 2)",
        ),
    ] {
        let res = eval_with_labels(&format!("file,u,v\nframe_0000.png,10,10\n{row}\n"));
        assert_one_line(&res, &[needle]);
        assert!(res.stdout.is_empty(), "{row}: evaluated anyway");
    }
    let res = eval_with_labels("file,u,v\nframe_0000.png,10,10\nframe_0001.png,99999,99999\n");
    assert_one_line(
        &res,
        &["frame_0001.png: label (99999.0, 99999.0) is outside the 720 x 576 image"],
    );
    let res = eval_with_labels("file,u,v\ngone.png,,\n");
    assert_one_line(&res, &["labels.csv:2: ", "gone.png: no such file"]);
}

#[test]
fn a_labels_csv_with_a_byte_order_mark_evaluates() {
    let res = eval_with_labels("\u{feff}file,u,v\nframe_0000.png,10,10\nframe_0001.png,,\n");
    assert!(res.status.success(), "{}", stderr(&res));
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&res.stdout).trim()).expect("json");
    assert_eq!(v["n"], 2);
}

// Row 12: the console with a camera file that cannot be a video.

/// Runs the console in a tmux terminal with `config` and returns its exit
/// code and what it wrote to stderr (redirected to a file).
fn console_in_tmux(config: &Path, work: &Path, name: &str) -> (String, String) {
    let (err, rc) = (
        work.join(format!("{name}.err")),
        work.join(format!("{name}.rc")),
    );
    let socket = format!("ctrvs-bad-input-{}-{name}", std::process::id());
    let script = format!(
        "'{}' --config '{}' 2>'{}'; echo $? >'{}'",
        env!("CARGO_BIN_EXE_ctrvs"),
        config.display(),
        err.display(),
        rc.display()
    );
    let started = Command::new("tmux")
        .args([
            "-L",
            &socket,
            "new-session",
            "-d",
            "-x",
            "100",
            "-y",
            "30",
            &script,
        ])
        .status()
        .expect("tmux (CI installs it in .ci/run)");
    assert!(started.success(), "tmux did not start");
    // A hang guard, not a speed check: the console must end on its own.
    let mut code = None;
    for _ in 0..600 {
        if let Ok(text) = std::fs::read_to_string(&rc)
            && !text.trim().is_empty()
        {
            code = Some(text.trim().to_string());
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let _ = Command::new("tmux")
        .args(["-L", &socket, "kill-server"])
        .status();
    let code = code.unwrap_or_else(|| panic!("{name}: the console did not exit within 60 s"));
    (code, std::fs::read_to_string(&err).unwrap_or_default())
}

#[test]
fn console_with_a_missing_or_text_camera_file_prints_only_the_clear_line() {
    let work = tempfile::tempdir().expect("tmp");
    let text_file = work.path().join("notes.txt");
    std::fs::write(&text_file, "not a video\n").expect("write");
    for (name, source, needle) in [
        (
            "missing",
            work.path().join("gone.avi"),
            "gone.avi: no such file",
        ),
        ("text", text_file.clone(), "notes.txt: not a readable video"),
        (
            "quoted-index",
            std::path::PathBuf::from("0"),
            "0: no such file (for capture device 0 write source = 0, without quotes)",
        ),
        ("folder", work.path().to_path_buf(), ": not a regular file"),
        (
            "broken-avi",
            crate::support::avi_cut_in_its_header(work.path()),
            "cut.avi: not a readable video",
        ),
    ] {
        let config = work.path().join(format!("{name}.toml"));
        std::fs::write(
            &config,
            format!(
                "[camera]\nsource = {:?}\n\n[record]\ndir = {:?}\n",
                source.display().to_string(),
                work.path().join("runs").display().to_string()
            ),
        )
        .expect("config");
        let (code, err) = console_in_tmux(&config, work.path(), name);
        assert_eq!(err.trim_end().lines().count(), 1, "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
        assert!(
            !err.contains("WARN") && !err.contains("OpenCV"),
            "{name}: {err}"
        );
        assert_ne!(code, "0", "{name}: {err}");
    }
}

#[test]
fn a_damaged_video_gives_json_lines_and_no_decoder_chatter() {
    // An MPEG-2 transport stream from FFmpeg's own encoder with 40 bytes
    // zeroed every 2000: the decoder reports damaged blocks as it goes.
    // FFmpeg logs them on stderr, or, once a log level is set, on stdout,
    // where they would break the JSON lines.
    let dir = tempfile::tempdir().expect("temp dir");
    let good = dir.path().join("good.ts");
    let made = Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
        ])
        .arg("testsrc2=size=320x240:rate=25")
        .args(["-t", "2", "-c:v", "mpeg2video", "-g", "25", "-f", "mpegts"])
        .arg(&good)
        .status()
        .unwrap_or_else(|e| panic!("ffmpeg: {e} (install it: bash scripts/setup.sh)"));
    assert!(made.success(), "ffmpeg could not write {}", good.display());
    let mut bytes = std::fs::read(&good).expect("the video");
    for start in (100..bytes.len().saturating_sub(40)).step_by(2000) {
        bytes[start..start + 40].fill(0);
    }
    let bad = dir.path().join("damaged.ts");
    std::fs::write(&bad, bytes).expect("write");
    let out = ctrvs(&["detect", s(&bad)]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.lines().count() > 10, "{stdout}");
    for line in stdout.lines() {
        assert!(line.starts_with('{'), "not a JSON line: {line}");
    }
    assert_eq!(stderr(&out), "", "stdout: {stdout}");
}
