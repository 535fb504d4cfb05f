//! Connect-time check of the controller's `$$` against `[motors.grbl]`.
//!
//! A wrong steps/unit silently scales every move, so a mismatch is always
//! reported; inch reports (`$13=1`) would corrupt every position, so they
//! are refused outright.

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
    fn inches_are_refused() {
        let s: BTreeMap<u16, f64> = [(13, 1.0)].into_iter().collect();
        assert!(check_settings(&s, &GrblConfig::default()).is_err());
    }
}
