//! Connect-time check of the controller's `$$` against `[motors.grbl]`.
//!
//! A wrong steps/unit silently scales every move, so a mismatch is always
//! reported; inch reports (`$13=1`) would corrupt every position, and a
//! zero, negative or NaN steps/unit, max rate or acceleration makes every
//! jog a silent no-op (its feed would be zero), so those are refused
//! outright.

use std::collections::BTreeMap;

use crate::config::GrblConfig;
use crate::hw::motors::MotorError;

/// The outcome of the settings check.
#[derive(Debug, Clone, PartialEq)]
pub struct SettingsCheck {
    /// Jog feed caps to use: the lower of config and controller, per axis.
    pub max_rate: [f64; 3],
    /// One line per mismatch, for the operator.
    pub warnings: Vec<String>,
}

const AXES: [&str; 3] = ["X (q1)", "Y (q2)", "Z (q3)"];

/// The per-axis settings without which no motion is possible: the first
/// number of each group of three (`$100..$102`), and what it is.
const MOTION_SETTINGS: [(u16, &str); 3] = [
    (100, "steps per unit"),
    (110, "max rate"),
    (120, "acceleration"),
];

/// Refuses a `$10x`, `$11x` or `$12x` that is not a positive number.
fn motion_possible(settings: &BTreeMap<u16, f64>) -> Result<(), MotorError> {
    for (first, what) in MOTION_SETTINGS {
        for (i, axis) in AXES.iter().enumerate() {
            let n = first + i as u16;
            if let Some(v) = settings.get(&n)
                && !(v.is_finite() && *v > 0.0)
            {
                return Err(MotorError::Refused(format!(
                    "controller reports ${n}={v} ({what} of {axis}): no motion is possible; set a positive value (see docs/grbl.md)"
                )));
            }
        }
    }
    Ok(())
}

/// Compares `$100..$102`, `$110..$112`, `$13` and `$10` with the config.
pub fn check_settings(
    settings: &BTreeMap<u16, f64>,
    g: &GrblConfig,
) -> Result<SettingsCheck, MotorError> {
    if settings.get(&13).is_some_and(|v| *v != 0.0) {
        return Err(MotorError::Refused(
            "controller reports in inches ($13=1); set $13=0".into(),
        ));
    }
    motion_possible(settings)?;
    let mut warnings = Vec::new();
    if settings.is_empty() {
        warnings.push("no $$ settings read; steps/unit and rates unchecked".into());
    }
    let mut max_rate = g.max_rate_per_min;
    for i in 0..3 {
        let n = 100 + i as u16;
        if let Some(v) = settings.get(&n) {
            let want = g.steps_per_unit[i];
            if (v - want).abs() > 1e-3 * want {
                warnings.push(format!(
                    "${n}={v} but motors.grbl.steps_per_unit expects {want} for {}: moves would be scaled by {:.4}",
                    AXES[i],
                    v / want
                ));
            }
        }
        let n = 110 + i as u16;
        if let Some(v) = settings.get(&n)
            && *v < max_rate[i]
        {
            warnings.push(format!(
                "${n}={v} is below motors.grbl.max_rate_per_min {} for {}; using {v}",
                max_rate[i], AXES[i]
            ));
            max_rate[i] = *v;
        }
    }
    if let Some(mask) = settings.get(&10)
        && (*mask as u32) & 1 == 0
    {
        warnings.push("$10 reports WPos; positions use WPos + WCO (set $10=1 for MPos)".into());
    }
    Ok(SettingsCheck { max_rate, warnings })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mismatch_warns_and_lower_rate_wins() {
        let g = GrblConfig::default();
        let s: BTreeMap<u16, f64> = [(100, 80.0), (101, 400.0), (102, 509.3), (110, 300.0)]
            .into_iter()
            .collect();
        let c = check_settings(&s, &g).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.warnings.len(), 2, "{:?}", c.warnings);
        assert_eq!(c.max_rate[0], 300.0);
        assert_eq!(c.max_rate[1], g.max_rate_per_min[1]);
    }

    #[test]
    fn settings_that_forbid_motion_are_refused() {
        for (n, v) in [
            (110, 0.0),
            (111, -5.0),
            (112, f64::NAN),
            (101, 0.0),
            (122, -1.0),
        ] {
            let s: BTreeMap<u16, f64> = [(n, v)].into_iter().collect();
            let e = check_settings(&s, &GrblConfig::default())
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.contains(&format!("${n}={v}")), "${n}={v}: {e}");
        }
    }

    #[test]
    fn inches_are_refused() {
        let s: BTreeMap<u16, f64> = [(13, 1.0)].into_iter().collect();
        assert!(check_settings(&s, &GrblConfig::default()).is_err());
    }
}
