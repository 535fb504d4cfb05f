//! The binary's foundation commands, run as a user would.

use crate::support::ctrvs;

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn help_and_version() {
    let help = ctrvs(&["--help"]);
    assert!(help.status.success());
    let out = text(&help.stdout);
    for word in [
        "check-config",
        "render",
        "--print-config-template",
        "--config",
    ] {
        assert!(out.contains(word), "--help lacks {word}:\n{out}");
    }
    let version = ctrvs(&["--version"]);
    assert_eq!(
        text(&version.stdout).trim(),
        format!("ctrvs {}", env!("CARGO_PKG_VERSION"))
    );
}

#[test]
fn check_config_accepts_the_default_and_prints_it() {
    let out = ctrvs(&["check-config", "config/default.toml"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let printed = text(&out.stdout);
    assert!(
        printed.contains("fx = 682.7") && printed.contains("[servo]"),
        "{printed}"
    );
}

#[test]
fn check_config_rejects_a_bad_file_with_one_line_and_exit_2() {
    let out = ctrvs(&[
        "check-config",
        "tests/invalid_configs/unknown_key_typo.toml",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("tests/invalid_configs/unknown_key_typo.toml:3: camera.fxx: "),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn printed_template_is_a_valid_config() {
    let out = ctrvs(&["--print-config-template"]);
    assert!(out.status.success());
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = dir.path().join("t.toml");
    std::fs::write(&path, &out.stdout).unwrap_or_else(|e| panic!("{e}"));
    let checked = ctrvs(&["check-config", &path.to_string_lossy()]);
    assert!(checked.status.success(), "{}", text(&checked.stderr));
}

#[test]
fn render_writes_frames_and_labels() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out_dir = dir.path().join("frames");
    let out = ctrvs(&[
        "render",
        "--out",
        &out_dir.to_string_lossy(),
        "--n",
        "12",
        "--seed",
        "5",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let labels = std::fs::read_to_string(out_dir.join("labels.csv")).unwrap_or_default();
    let rows: Vec<&str> = labels.lines().collect();
    assert_eq!(rows[0], "file,u,v");
    assert_eq!(rows.len(), 13);
    for row in &rows[1..] {
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(cols.len(), 3, "{row}");
        assert!(out_dir.join(cols[0]).exists(), "{} missing", cols[0]);
        assert_eq!(cols[1].is_empty(), cols[2].is_empty(), "{row}");
    }
    // Same seed, same frames.
    let again = dir.path().join("again");
    ctrvs(&[
        "render",
        "--out",
        &again.to_string_lossy(),
        "--n",
        "12",
        "--seed",
        "5",
    ]);
    assert_eq!(
        labels,
        std::fs::read_to_string(again.join("labels.csv")).unwrap_or_default()
    );
    let a = std::fs::read(out_dir.join("frame_0003.png")).unwrap_or_default();
    assert!(!a.is_empty() && a == std::fs::read(again.join("frame_0003.png")).unwrap_or_default());
}

#[test]
fn bad_arguments_fail_with_exit_2() {
    let out = ctrvs(&["render", "--n", "abc", "--out", "x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("invalid value 'abc'"),
        "{}",
        text(&out.stderr)
    );
    let out = ctrvs(&[
        "--config",
        "tests/invalid_configs/negative_focal.toml",
        "render",
        "--out",
        "/tmp/ctrvs-never",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("camera.fy: must be between 1 and 100000"));
    // An --out that cannot be a folder: refused like sim's and report's.
    let file = tempfile::NamedTempFile::new().unwrap_or_else(|e| panic!("{e}"));
    let out = ctrvs(&["render", "--out", &file.path().to_string_lossy()]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("not a folder"),
        "{}",
        text(&out.stderr)
    );
    // A tissue photograph that is not there: refused before the first frame.
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = dir.path().join("photo.toml");
    std::fs::write(&config, "[camera]\ntissue_photo = \"no/such/photo.jpg\"\n")
        .unwrap_or_else(|e| panic!("{e}"));
    let frames = dir.path().join("frames");
    let out = ctrvs(&[
        "--config",
        &config.to_string_lossy(),
        "render",
        "--out",
        &frames.to_string_lossy(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert_eq!(
        text(&out.stderr),
        "ctrvs render: camera.tissue_photo: no/such/photo.jpg: no such file\n"
    );
    assert!(!frames.join("frame_0000.png").exists());
}

/// The console without a terminal (`ssh bench ctrvs`, a pipe): one line
/// that says how to get one, exit 2, nothing on stdout.
#[test]
fn the_console_without_a_terminal_says_how_to_get_one() {
    let out = run_with_stdout(&[], std::process::Stdio::piped());
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert_eq!(
        text(&out.stderr),
        "ctrvs: the console needs a terminal (stdout is not a tty; over SSH: ssh -t HOST ctrvs)\n"
    );
    assert!(out.stdout.is_empty());
}

/// The reports of commands that print one (`print!` used to panic on
/// these): the config template, check-config, a study, an evaluation, the
/// key bindings.
const REPORTING: [&[&str]; 5] = [
    &["--print-config-template"],
    &["keys"],
    &["check-config", "config/default.toml"],
    &[
        "sim",
        "--study",
        "singular3",
        "--geometry-only",
        "--runs",
        "2",
    ],
    &["detect", "--eval", "synthetic", "--n", "3"],
];

fn run_with_stdout(args: &[&str], stdout: std::process::Stdio) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .stdout(stdout)
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("run")
}

/// `ctrvs sim ... | head -1` with the reader gone before the report: the
/// command ends as it would have, exit 0, nothing on stderr.
#[test]
fn invariant_4_a_report_to_a_closed_pipe_ends_quietly_without_a_panic() {
    for args in REPORTING {
        let (reader, writer) = std::io::pipe().expect("pipe");
        drop(reader);
        let out = run_with_stdout(args, writer.into());
        let err = text(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(out.status.success(), "{args:?}: {:?} {err}", out.status);
    }
}

/// A report to a full disk: one line on stderr, exit 1, no panic.
#[cfg(target_os = "linux")]
#[test]
fn invariant_4_a_report_that_cannot_be_written_is_one_line_and_exit_1() {
    for args in REPORTING {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full");
        let out = run_with_stdout(args, full.into());
        let err = text(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        let lines: Vec<&str> = err
            .lines()
            .filter(|l| l.contains("standard output"))
            .collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].contains("No space left on device"), "{err}");
    }
}

/// An error line to a stderr that cannot take it (a full disk; after a
/// hang-up, a dead pty): the command still ends with its own exit code,
/// not a panic's 101.
#[cfg(target_os = "linux")]
#[test]
fn invariant_4_an_error_line_to_an_unwritable_stderr_keeps_the_exit_code() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["detect", "--eval", "/nonexistent"])
        .stderr(full)
        .status()
        .expect("run");
    assert_eq!(status.code(), Some(2));
}
