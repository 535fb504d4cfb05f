//! Config files: the shipped ones parse; each bad file fails with the exact
//! error its first line expects (`# expect: LINE: key: reason`).

use std::path::{Path, PathBuf};

use ctrvs::config::{Config, TEMPLATE, load_config, parse_config};

fn files_in(dir: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn default_config_parses_and_equals_builtin_defaults() {
    let c = load_config(Path::new("config/default.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c, Config::default());
}

#[test]
fn template_is_the_default_file() {
    let c = parse_config(TEMPLATE, Path::new("template")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c, Config::default());
    assert_eq!(
        TEMPLATE,
        std::fs::read_to_string("config/default.toml").unwrap_or_default()
    );
}

#[test]
fn every_shipped_config_parses() {
    let files = files_in("config");
    assert!(!files.is_empty());
    for f in files {
        load_config(&f).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn every_invalid_config_fails_with_its_expected_message() {
    let files = files_in("tests/invalid_configs");
    assert!(
        files.len() >= 10,
        "expected a dozen bad configs, found {}",
        files.len()
    );
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| {
                panic!(
                    "{}: first line must be `# expect: LINE: key: reason`",
                    f.display()
                )
            });
        let err = load_config(&f)
            .err()
            .unwrap_or_else(|| panic!("{} parsed but should fail", f.display()));
        let shown = err.to_string();
        assert!(
            !shown.contains('\n'),
            "{}: error spans lines: {shown}",
            f.display()
        );
        let want = format!("{}:{expect}", f.display());
        assert!(
            shown.starts_with(want.trim_end()),
            "{}:\n  got  {shown}\n  want {want}",
            f.display()
        );
    }
}

#[test]
fn missing_file_is_a_one_line_error() {
    let err = load_config(Path::new("no/such/file.toml"))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(err.starts_with("no/such/file.toml: cannot read: "), "{err}");
}

/// The mock motors read zero where the plant starts, so a mock config that
/// models its own start need not repeat it in `[motors]` (in degrees).
#[test]
fn a_mock_config_without_joint_at_zero_zeroes_the_motors_at_its_plant_start() {
    let text = "[plant]\nstart_s1_mm = 60.0\nstart_s2_mm = 40.0\nstart_theta2_rad = 0.5\n";
    let c = parse_config(text, Path::new("own-start.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(c.motors.joint_at_zero, [60.0, 40.0, 0.5_f64.to_degrees()]);
}

/// On a real controller motor zero is where the machine was homed or
/// switched on, which the plant cannot know: the key keeps its default.
#[test]
fn a_grbl_config_without_joint_at_zero_keeps_the_default_whatever_the_plant() {
    let text =
        "[plant]\nstart_s1_mm = 60.0\n[motors]\ndriver = \"grbl\"\nport = \"/dev/ttyUSB0\"\n";
    let c = parse_config(text, Path::new("bench.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        c.motors.joint_at_zero,
        Config::default().motors.joint_at_zero
    );
}

#[test]
fn a_camera_source_is_a_stream_only_with_a_stream_scheme() {
    use ctrvs::config::CameraSource;
    let source = |text: &str| {
        parse_config(
            &format!("[camera]\nsource = {text:?}\n"),
            Path::new("t.toml"),
        )
        .map(|c| c.camera.source)
        .map_err(|e| e.to_string())
    };
    for url in [
        "rtsp://10.0.0.5:554/stream1",
        "UDP://127.0.0.1:5600",
        "http://cam/video.mjpg",
    ] {
        assert_eq!(source(url), Ok(CameraSource::Stream(url.into())));
    }
    assert_eq!(
        source("clips/run 3.avi"),
        Ok(CameraSource::File(PathBuf::from("clips/run 3.avi")))
    );
    for (text, why) in [
        ("ftp://cam/live", "unknown stream scheme `ftp://`"),
        ("rtsp://", "names no host"),
    ] {
        let err = source(text).expect_err(text);
        assert!(err.contains(why) && !err.contains('\n'), "{text}: {err}");
    }
}
