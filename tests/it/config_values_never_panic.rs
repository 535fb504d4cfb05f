//! Issue #9 item 4: any value that check-config accepts must not panic any
//! command.
//!
//! One numeric key of config/default.toml at a time is set to a value across
//! and beyond its range (0, negatives, huge, tiny, scaled defaults). A value
//! the validator refuses must be refused in one line; a value it accepts
//! drives the real binary through `sim --runs 1 --geometry-only` (the
//! noise, singular3 and confined studies in turn; the full rendering
//! pipeline takes ~10 s per run in a debug build), `render` (one
//! frame), `detect` (one frame) and `hw jog` on the mock driver, none of
//! which may panic or abort.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, RngSeed, TestRunner};
use toml::{Table, Value};

use ctrvs::config::{TEMPLATE, parse_config};

/// A numeric leaf of the template: the table path, the key, and the
/// element index for arrays.
#[derive(Debug, Clone)]
struct Leaf {
    table: Vec<String>,
    key: String,
    element: Option<usize>,
    default: Value,
}

fn template() -> Table {
    TEMPLATE
        .parse::<Table>()
        .unwrap_or_else(|e| panic!("template: {e}"))
}

fn is_number(v: &Value) -> bool {
    matches!(v, Value::Integer(_) | Value::Float(_))
}

/// Every numeric key (and array element) of the template, in file order.
fn numeric_leaves() -> &'static [Leaf] {
    static LEAVES: OnceLock<Vec<Leaf>> = OnceLock::new();
    LEAVES.get_or_init(|| {
        let mut out = Vec::new();
        collect(&template(), &mut Vec::new(), &mut out);
        assert!(out.len() > 80, "only {} numeric keys found", out.len());
        out
    })
}

fn collect(table: &Table, path: &mut Vec<String>, out: &mut Vec<Leaf>) {
    for (key, value) in table {
        let leaf = |element, default: &Value| Leaf {
            table: path.clone(),
            key: key.clone(),
            element,
            default: default.clone(),
        };
        match value {
            v if is_number(v) => out.push(leaf(None, v)),
            Value::Array(items) => {
                for (i, item) in items.iter().enumerate().filter(|(_, v)| is_number(v)) {
                    out.push(leaf(Some(i), item));
                }
            }
            Value::Table(inner) => {
                path.push(key.clone());
                collect(inner, path, out);
                path.pop();
            }
            _ => {}
        }
    }
}

/// The template with one leaf set to `value`, as TOML text.
fn mutated(leaf: &Leaf, value: Value) -> String {
    let mut root = template();
    let mut table = &mut root;
    for name in &leaf.table {
        table = match table.get_mut(name) {
            Some(Value::Table(t)) => t,
            _ => panic!("no table {name}"),
        };
    }
    match (table.get_mut(&leaf.key), leaf.element) {
        (Some(Value::Array(items)), Some(i)) => items[i] = value,
        (Some(slot), None) => *slot = value,
        _ => panic!("no key {}", leaf.key),
    }
    toml::to_string(&root).unwrap_or_else(|e| panic!("{e}"))
}

/// A value for `leaf`: special values, or its default scaled. Integers stay
/// integers (a float for an integer key is a type error, refused early).
fn value_for(leaf: &Leaf, pick: usize, scale: f64) -> Value {
    match &leaf.default {
        Value::Integer(d) => {
            let special = [0, -1, 1, i64::MAX, i64::MIN, 2 * d + 1];
            match special.get(pick) {
                Some(v) => Value::Integer(*v),
                None => Value::Integer((*d as f64 * scale).round() as i64),
            }
        }
        other => {
            let d = other.as_float().unwrap_or(1.0);
            let special = [0.0, -1.0, 1e308, -1e308, 1e-300, 1e18, f64::NAN];
            match special.get(pick) {
                Some(v) => Value::Float(*v),
                None => Value::Float(if d == 0.0 { scale } else { d * scale }),
            }
        }
    }
}

fn scratch() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().unwrap_or_else(|e| panic!("{e}")))
        .path()
}

fn run(config: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .arg("--config")
        .arg(config)
        .args(args)
        .current_dir(scratch())
        .output()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// One frame of the default scene, for `detect`.
fn reference_frame() -> &'static Path {
    static FRAME: OnceLock<PathBuf> = OnceLock::new();
    FRAME.get_or_init(|| {
        let config = scratch().join("default.toml");
        std::fs::write(&config, TEMPLATE).unwrap_or_else(|e| panic!("{e}"));
        let out = scratch().join("reference");
        let o = run(
            &config,
            &["render", "--out", &out.to_string_lossy(), "--n", "1"],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out.join("frame_0000.png")
    })
}

/// The studies, one per case in turn: noise uses its own levels, singular3
/// and confined the config's `plant.noise_px` and obstacles.
const STUDIES: [&str; 3] = ["noise", "singular3", "confined"];

/// The commands an accepted config must survive.
fn commands(out: &str, frame: &str, study: &str) -> [Vec<String>; 4] {
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    [
        v(&["sim", "--study", study, "--runs", "1", "--geometry-only"]),
        v(&["render", "--out", out, "--n", "1"]),
        v(&["detect", frame]),
        v(&["hw", "jog", "q1", "1"]),
    ]
}

fn check_no_panic(text: &str, study: &str) -> Result<(), TestCaseError> {
    let config = scratch().join("case.toml");
    std::fs::write(&config, text).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let out = scratch().join("frames").to_string_lossy().into_owned();
    let frame = reference_frame().to_string_lossy().into_owned();
    for args in commands(&out, &frame, study) {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(&config, &args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        prop_assert!(
            o.status.code().is_some_and(|c| c != 101) && !stderr.contains("panicked"),
            "`ctrvs {}` with an accepted config: {:?}\n{stderr}\nconfig:\n{text}",
            args.join(" "),
            o.status
        );
    }
    Ok(())
}

/// How many cases the validator accepted (and so ran the commands).
static ACCEPTED: AtomicUsize = AtomicUsize::new(0);

fn case(index: usize, pick: usize, scale: f64) -> Result<(), TestCaseError> {
    let leaves = numeric_leaves();
    let leaf = &leaves[index % leaves.len()];
    let text = mutated(leaf, value_for(leaf, pick, scale));
    match parse_config(&text, Path::new("case.toml")) {
        Ok(_) => {
            let n = ACCEPTED.fetch_add(1, Ordering::SeqCst);
            check_no_panic(&text, STUDIES[n % STUDIES.len()])
        }
        Err(e) => {
            prop_assert!(!e.to_string().contains('\n'), "{e}");
            Ok(())
        }
    }
}

#[test]
fn any_value_check_config_accepts_panics_no_command() {
    // About half the cases are accepted and cost four process runs each
    // (~0.4 s each in a debug build). Fixed seed: the same cases every run.
    let config = ProptestConfig {
        cases: 150,
        rng_seed: RngSeed::Fixed(9),
        failure_persistence: None,
        max_shrink_iters: 16,
        ..ProptestConfig::default()
    };
    let scale = prop_oneof![
        Just(0.5),
        Just(2.0),
        Just(10.0),
        Just(1e3),
        Just(-2.0),
        1e-3f64..1e3
    ];
    let mut runner = TestRunner::new(config);
    runner
        .run(
            &(0usize..1000, 0usize..14, scale),
            |(index, pick, scale)| case(index, pick, scale),
        )
        .unwrap_or_else(|e| panic!("{e}"));
    let accepted = ACCEPTED.load(Ordering::SeqCst);
    eprintln!("{accepted} of 150 mutated configs accepted and run");
    assert!(
        accepted >= 45,
        "only {accepted} accepted cases: the test would prove little"
    );
}

/// Keys whose every value is meaningful: any seed is a seed.
const UNBOUNDED: &[&str] = &["seed"];

/// Every numeric key of the template has an upper and a lower bound (not
/// merely "finite"): huge and hugely negative values are refused, naming
/// the key.
#[test]
fn every_numeric_key_of_the_template_is_bounded() {
    for leaf in numeric_leaves() {
        if UNBOUNDED.contains(&leaf.key.as_str()) {
            continue;
        }
        let extremes = match leaf.default {
            Value::Integer(_) => [Value::Integer(i64::MAX), Value::Integer(i64::MIN)],
            _ => [Value::Float(1e300), Value::Float(-1e300)],
        };
        for value in extremes {
            let shown = match &value {
                Value::Float(f) => format!("{f:e}"),
                other => other.to_string(),
            };
            let text = mutated(leaf, value);
            let err = parse_config(&text, Path::new("case.toml"))
                .err()
                .map(|e| e.to_string())
                .unwrap_or_else(|| panic!("{leaf:?} = {shown} accepted"));
            assert!(!err.contains('\n'), "{err}");
            assert!(
                err.contains(&format!("{}: ", leaf.key)),
                "{leaf:?} = {shown}: the error names another key: {err}"
            );
        }
    }
}
