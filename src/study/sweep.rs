//! `ctrvs sim --sweep KEY=V1,V2,...`: one study per value of one numeric
//! config key, so anyone can see whether a result is knife-edge.
//!
//! The key is a dotted path into the config as written in TOML
//! (`servo.kappa_min`, `study.confined.contact.breakaway[0]`); an array
//! element is named by `[i]`, a whole array key sets every element. Each
//! value's config is validated like a config file, so a sweep cannot run a
//! study on a value `check-config` would refuse.

use std::fmt::Write as _;

use serde_json::{Value, json};
use toml::Value as Toml;

use super::output::{finite_or_dash, outcomes_text};
use super::{LawSummary, StudyReport};
use crate::config::validate::validate;
use crate::config::{Config, MotorDriver};

/// A parsed `--sweep KEY=V1,V2,...`.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    /// The dotted key as given (with its `[i]`, if any).
    pub key: String,
    path: Vec<String>,
    index: Option<usize>,
    pub values: Vec<f64>,
}

/// Parses `KEY=V1,V2,...`; the error says what is wrong.
pub fn parse_sweep(s: &str) -> Result<SweepSpec, String> {
    let (key, values) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}': expected KEY=V1,V2,... (e.g. servo.kappa_min=0,0.1,0.2)"))?;
    let key = key.trim();
    let (name, index) = match key.strip_suffix(']').and_then(|k| k.split_once('[')) {
        Some((name, i)) => (
            name,
            Some(
                i.parse::<usize>()
                    .map_err(|_| format!("'{key}': the index in [..] must be 0, 1, 2, ..."))?,
            ),
        ),
        None => (key, None),
    };
    let path: Vec<String> = name.split('.').map(|p| p.trim().to_string()).collect();
    if path.iter().any(String::is_empty) || path.len() < 2 {
        return Err(format!(
            "'{key}': expected a dotted key such as servo.kappa_min"
        ));
    }
    let values = values
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("'{}' is not a finite number", v.trim()))
        })
        .collect::<Result<Vec<f64>, String>>()?;
    if values.is_empty() {
        return Err(format!("'{s}': no values"));
    }
    Ok(SweepSpec {
        key: key.to_string(),
        path,
        index,
        values,
    })
}

/// `base` with the swept key set to `value`, validated.
pub fn with_value(base: &Config, spec: &SweepSpec, value: f64) -> Result<Config, String> {
    let mut doc = Toml::try_from(base).map_err(|e| format!("cannot represent the config: {e}"))?;
    let mut node = &mut doc;
    for part in &spec.path {
        node = node
            .as_table_mut()
            .and_then(|t| t.get_mut(part.as_str()))
            .ok_or_else(|| format!("{}: no such key", spec.key))?;
    }
    let set = |slot: &mut Toml| -> Result<(), String> {
        *slot = match slot {
            Toml::Integer(_) if value.fract() == 0.0 && value.abs() < 9.0e15 => {
                Toml::Integer(value as i64)
            }
            Toml::Integer(_) => {
                return Err(format!(
                    "{}: needs a whole number, not {}",
                    spec.key,
                    value_text(value)
                ));
            }
            Toml::Float(_) => Toml::Float(value),
            _ => return Err(format!("{}: not a numeric key", spec.key)),
        };
        Ok(())
    };
    match (node, spec.index) {
        (Toml::Array(items), Some(i)) => {
            let slot = items
                .get_mut(i)
                .ok_or_else(|| format!("{}: index {i} is past the array's end", spec.key))?;
            set(slot)?;
        }
        (Toml::Array(items), None) => {
            for slot in items.iter_mut() {
                set(slot)?;
            }
        }
        (_, Some(_)) => return Err(format!("{}: not an array", spec.key)),
        (slot, None) => set(slot)?,
    }
    let mut config: Config = doc.try_into().map_err(|e| format!("{}: {e}", spec.key))?;
    if config.motors.driver == MotorDriver::Mock && spec.key.starts_with("plant.start_") {
        config.zero_motors_at_plant_start();
    }
    validate(&config)
        .map_err(|(key, why)| format!("{} = {}: {key}: {why}", spec.key, value_text(value)))?;
    Ok(config)
}

/// A swept value as text for messages and the table: as written when that
/// is short, else in exponent form (Rust writes 1e308 with all its 309
/// digits, which buried the refusal of `--sweep servo.eta_px=1e308`).
fn value_text(value: f64) -> String {
    let plain = value.to_string();
    if plain.len() <= 12 {
        plain
    } else {
        format!("{value:e}")
    }
}

/// One study per value.
#[derive(Debug, Clone)]
pub struct SweepReport {
    pub spec: SweepSpec,
    pub reports: Vec<(f64, StudyReport)>,
}

/// The stdout table: one row per value and law (pooled over levels).
/// A statistic with no run to take it from (every initialisation refused,
/// or no successful run for the distance) shows as "—", and the outcomes
/// column says why, as in the study's own table.
pub fn table(sweep: &SweepReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "sweep {} over {} values (oracle: draws that Eq. 6 with the plant's true Jacobian finishes)\n{:<14} {:<12} {:>8} {:>12} {:>12} {:>12} {:>10} {:>9} {:>9}  outcomes",
        sweep.spec.key,
        sweep.spec.values.len(),
        "value",
        "law",
        "success",
        "max cond",
        "peak cond",
        "distance px",
        "J err",
        "redraws",
        "oracle"
    );
    for (value, r) in &sweep.reports {
        for s in &r.overall {
            let _ = writeln!(
                out,
                "{:<14} {:<12} {:>7.0}% {:>12} {:>12} {:>12} {:>10} {:>9} {:>9}  {}",
                value_text(*value),
                s.law.paper_name(),
                100.0 * s.success_rate,
                finite_or_dash(s.max_cond.mean, |v| format!("{v:.3}")),
                finite_or_dash(s.peak_cond, |v| format!("{v:.3e}")),
                finite_or_dash(s.distance_px.mean, |v| format!("{v:.2}")),
                finite_or_dash(s.jacobian_error.mean, |v| format!("{:.0}%", 100.0 * v)),
                r.redraws,
                format!("{}/{}", r.oracle_reached, r.draws()),
                outcomes_text(s)
            );
        }
    }
    out
}

fn law_row(s: &LawSummary) -> Value {
    let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    json!({
        "success_rate": num(s.success_rate),
        "max_cond": num(s.max_cond.mean),
        "peak_cond": num(s.peak_cond),
        "avg_cond": num(s.avg_cond.mean),
        "distance_px": num(s.distance_px.mean),
        "jacobian_error": num(s.jacobian_error.mean),
    })
}

/// The one-line JSON of `--sweep --json`.
pub fn json_summary(sweep: &SweepReport) -> Value {
    let rows: Vec<Value> = sweep
        .reports
        .iter()
        .map(|(value, r)| {
            let mut laws = serde_json::Map::new();
            for s in &r.overall {
                laws.insert(s.law.key().to_string(), law_row(s));
            }
            json!({"value": value, "redraws": r.redraws, "unreachable": r.unreachable, "oracle_reached": r.oracle_reached, "laws": laws})
        })
        .collect();
    json!({
        "study": sweep.reports.first().map(|(_, r)| r.kind.key()),
        "sweep": sweep.spec.key,
        "rows": rows,
    })
}

/// `sweep.csv`: one row per value and law.
pub fn csv(sweep: &SweepReport) -> String {
    let mut w = String::from(
        "key,value,law,runs,success_rate,avg_cond,max_cond,peak_cond,distance_px,jacobian_error,redraws,unreachable,oracle_reached\n",
    );
    for (value, r) in &sweep.reports {
        for s in &r.overall {
            let _ = writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                sweep.spec.key,
                value,
                s.law.key(),
                s.runs,
                s.success_rate,
                s.avg_cond.mean,
                s.max_cond.mean,
                s.peak_cond,
                s.distance_px.mean,
                s.jacobian_error.mean,
                r.redraws,
                r.unreachable,
                r.oracle_reached
            );
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_sets_scalars_and_array_elements() {
        let base = Config::default();
        let s = parse_sweep("servo.kappa_min=0,0.1").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.values, vec![0.0, 0.1]);
        let c = with_value(&base, &s, 0.1).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.servo.kappa_min, 0.1);
        let s = parse_sweep("study.confined.contact.breakaway[2]=0.02")
            .unwrap_or_else(|e| panic!("{e}"));
        let c = with_value(&base, &s, 0.02).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.study.confined.contact.breakaway[2], 0.02);
        let s = parse_sweep("servo.max_steps=50").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            with_value(&base, &s, 50.0).map(|c| c.servo.max_steps),
            Ok(50)
        );
    }

    #[test]
    fn a_sweep_of_the_mock_plant_start_moves_motor_zero_with_it() {
        let s = parse_sweep("plant.start_s1_mm=45").unwrap_or_else(|e| panic!("{e}"));
        let c = with_value(&Config::default(), &s, 45.0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.plant.start_s1_mm, 45.0);
        assert_eq!(c.motors.joint_at_zero[0], 45.0);
        let s = parse_sweep("plant.start_theta2_rad=0.5").unwrap_or_else(|e| panic!("{e}"));
        let c = with_value(&Config::default(), &s, 0.5).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.motors.joint_at_zero[2], 0.5_f64.to_degrees());
    }

    #[test]
    fn bad_sweeps_are_refused_with_a_reason() {
        let base = Config::default();
        assert!(parse_sweep("servo.kappa").is_err());
        assert!(parse_sweep("servo.kappa=a").is_err());
        assert!(parse_sweep("kappa=1").is_err());
        let s = parse_sweep("servo.nope=1").unwrap_or_else(|e| panic!("{e}"));
        assert!(with_value(&base, &s, 1.0).is_err_and(|e| e.contains("no such key")));
        let s = parse_sweep("servo.kappa_max=5").unwrap_or_else(|e| panic!("{e}"));
        assert!(with_value(&base, &s, 5.0).is_err());
        let s = parse_sweep("servo.max_steps=1.5").unwrap_or_else(|e| panic!("{e}"));
        assert!(with_value(&base, &s, 1.5).is_err());
    }

    #[test]
    fn a_huge_value_is_refused_in_one_short_line() {
        let s = parse_sweep("servo.eta_px=1e308").unwrap_or_else(|e| panic!("{e}"));
        let why = with_value(&Config::default(), &s, 1e308).expect_err("out of range");
        assert!(why.starts_with("servo.eta_px = 1e308: "), "{why}");
        assert!(why.len() < 120, "{why}");
        assert_eq!(value_text(0.1), "0.1");
        assert_eq!(value_text(-2.5e-9), "-2.5e-9");
    }
}
