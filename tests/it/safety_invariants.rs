//! Safety invariants 3 and 4 of the README, on arbitrary input.
//! (Invariants 1 and 2 are named in tests/tui_app.rs, tests/console_e2e.rs and
//! src/runtime/supervisor.rs.)

use std::path::Path;

use proptest::prelude::*;

use ctrvs::config::{Config, parse_config};
use ctrvs::hw::{AtJointLimit, LimitedMotors, MockRig, Motors};
use ctrvs::units::JointVector;

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, .. ProptestConfig::default() })]

    /// Whatever a law or an operator asks for, the motors only ever see a
    /// step within the maximum step, towards a position within the limits.
    #[test]
    fn invariant_3_every_step_is_clamped_by_max_step_and_joint_limits(
        steps in proptest::collection::vec((-80.0f64..80.0, -80.0f64..80.0, -8.0f64..8.0), 1..20)
    ) {
        let config = Config::default();
        let rig = MockRig::new(&config);
        let limits = config.motors.step_limits();
        let mut motors = LimitedMotors::new(rig.motors(), limits.clone(), AtJointLimit::Clamp);
        for (a, b, c) in steps {
            let sent = motors.start_move(&JointVector::new(a, b, c)).map_err(|e| TestCaseError::fail(e.to_string()))?;
            for i in 0..3 {
                prop_assert!(sent[i].abs() <= limits.max_step_rad[i] + 1e-9, "step {sent:?}");
            }
            let at = motors.poll().map_err(|e| TestCaseError::fail(e.to_string()))?.position_rad.unwrap_or_default();
            prop_assert!(limits.within(&at), "position {at:?} outside the joint limits");
        }
    }

    /// Any config text yields a config or one line of error, never a panic.
    #[test]
    fn invariant_4_any_config_text_is_parsed_or_rejected_in_one_line(text in "\\PC{0,200}") {
        if let Err(e) = parse_config(&text, Path::new("fuzz.toml")) {
            let shown = e.to_string();
            prop_assert!(!shown.contains('\n'), "{shown}");
            prop_assert!(shown.starts_with("fuzz.toml:"), "{shown}");
        }
    }

    /// Config-shaped text with random keys and values: same promise.
    #[test]
    fn invariant_4_config_shaped_text_is_parsed_or_rejected_in_one_line(
        section in "(camera|plant|motors|servo|detector|safety|record|console|x)",
        key in "[a-z_]{1,12}",
        value in "(-?[0-9]{1,4}(\\.[0-9]{1,3})?|\"[a-z]{0,6}\"|true|\\[1, 2\\]|nan|inf)",
    ) {
        let text = format!("[{section}]\n{key} = {value}\n");
        if let Err(e) = parse_config(&text, Path::new("fuzz.toml")) {
            prop_assert!(!e.to_string().contains('\n'), "{e}");
        }
    }
}
