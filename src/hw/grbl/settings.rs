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
    warnings.extend(stop_confirm_too_short(
        settings,
        &max_rate,
        g.stop_confirm_ms,
    ));
    Ok(SettingsCheck { max_rate, warnings })
}

/// A STOP is confirmed when motion has ended; past `stop_confirm_ms` the
/// link escalates to a soft reset, which loses the position. The controller
/// needs `rate / acceleration` to brake from its jog feed cap, so a shorter
/// bound turns every STOP at full speed into a reset (found against
/// grbl-sim, whose default acceleration is 10 mm/s^2).
fn stop_confirm_too_short(
    settings: &BTreeMap<u16, f64>,
    max_rate: &[f64; 3],
    stop_confirm_ms: u64,
) -> Option<String> {
    let (axis, braking_ms) = (0..3)
        .filter_map(|i| {
            let accel = settings.get(&(120 + i as u16))?;
            Some((i, max_rate[i] / 60.0 / accel * 1e3))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    (braking_ms > stop_confirm_ms as f64).then(|| {
        format!(
            "motors.grbl.stop_confirm_ms = {stop_confirm_ms} is shorter than the {braking_ms:.0} ms {} needs to brake from {} units/min (${}): a STOP at full speed would end in a soft reset and an unknown position; set it to at least {:.0}",
            AXES[axis],
            max_rate[axis],
            120 + axis,
            (braking_ms * 1.5 / 100.0).ceil() * 100.0
        )
    })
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
    fn a_stop_bound_shorter_than_braking_is_reported() {
        // grbl-sim's defaults: 500 mm/min, 10 mm/s^2: 833 ms to brake.
        let s: BTreeMap<u16, f64> = (110..=112)
            .map(|n| (n, 500.0))
            .chain((120..=122).map(|n| (n, 10.0)))
            .collect();
        let mut g = GrblConfig {
            max_rate_per_min: [500.0; 3],
            ..GrblConfig::default()
        };
        g.stop_confirm_ms = 500;
        let c = check_settings(&s, &g).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            c.warnings
                .iter()
                .any(|w| w.contains("stop_confirm_ms = 500") && w.contains("833 ms")),
            "{:?}",
            c.warnings
        );
        g.stop_confirm_ms = 1300;
        let c = check_settings(&s, &g).unwrap_or_else(|e| panic!("{e}"));
        assert!(!c.warnings.iter().any(|w| w.contains("stop_confirm_ms")));
    }

    #[test]
    fn inches_are_refused() {
        let s: BTreeMap<u16, f64> = [(13, 1.0)].into_iter().collect();
        assert!(check_settings(&s, &GrblConfig::default()).is_err());
    }
}
