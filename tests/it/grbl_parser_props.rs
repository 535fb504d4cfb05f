//! Properties of the GRBL reply parser: no byte sequence panics it, and a
//! status report is read by key whatever the order of its fields.

use ctrvs::hw::grbl::protocol::{
    GrblState, Reply, alarm_meaning, error_meaning, jog_axes, jog_line, parse_line,
};
use proptest::prelude::*;

proptest! {
    #[test]
    fn any_bytes_parse_without_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let r = parse_line(&bytes);
        // Acks are only ever the two exact forms.
        if r == Reply::Ok {
            let text = String::from_utf8_lossy(&bytes);
            prop_assert_eq!(text.trim_matches(|c| c == '\r' || c == '\n' || c == ' '), "ok");
        }
    }

    #[test]
    fn printable_noise_parses_without_panic(s in "[ -~]{0,120}") {
        let _ = parse_line(s.as_bytes());
        let _ = parse_line(format!("<{s}>").as_bytes());
        let _ = parse_line(format!("<Idle|{s}>").as_bytes());
        let _ = jog_axes(&s);
    }

    #[test]
    fn status_fields_in_any_order_yield_the_same_position(
        x in -1000.0f64..1000.0, y in -1000.0f64..1000.0, z in -1000.0f64..1000.0,
        order in Just(vec![0usize, 1, 2, 3, 4]).prop_shuffle(),
        keep in proptest::collection::vec(any::<bool>(), 5),
        state in prop_oneof![Just("Idle"), Just("Jog"), Just("Run"), Just("Hold:0"), Just("Hold:1"), Just("Alarm"), Just("Door:2")],
    ) {
        let mpos = format!("MPos:{x:.3},{y:.3},{z:.3}");
        let extras = ["FS:500,0", "Ov:100,100,100", "WCO:1.000,2.000,3.000", "Bf:15,127", "Pn:XZ"];
        let mut fields = vec![mpos];
        for (i, k) in order.iter().zip(&keep) {
            if *k { fields.push(extras[*i].to_string()); }
        }
        // MPos moves around too.
        let n = fields.len();
        fields.rotate_left(order[0] % n);
        let line = format!("<{state}|{}>", fields.join("|"));
        let Reply::Status(s) = parse_line(line.as_bytes()) else {
            return Err(TestCaseError::fail(format!("not a status: {line}")));
        };
        prop_assert_eq!(Some(s.state), GrblState::parse(state));
        let p = s.mpos.unwrap_or([f64::NAN; 3]);
        for (got, want) in p.iter().zip([x, y, z]) {
            prop_assert!((got - want).abs() < 1e-3, "{} vs {} in {}", got, want, line);
        }
    }

    #[test]
    fn jog_lines_fit_grbl_and_round_trip(
        x in -50.0f64..50.0, y in -50.0f64..50.0, z in -7.0f64..7.0, f in 0.0001f64..20000.0,
    ) {
        if let Some(line) = jog_line([x, y, z], f) {
            prop_assert!(line.len() < 80, "{}", line);
            let (d, feed) = jog_axes(&line).unwrap_or(([f64::NAN; 3], f64::NAN));
            for (got, want) in d.iter().zip([x, y, z]) {
                prop_assert!((got - want).abs() <= 5e-5 + 1e-12, "{} vs {}", got, want);
            }
            prop_assert!((feed - f.max(0.1)).abs() <= 0.05 + 1e-9);
            prop_assert!(feed > 0.0);
        } else {
            prop_assert!(x.abs() < 5e-5 && y.abs() < 5e-5 && z.abs() < 5e-5);
        }
    }

    #[test]
    fn every_code_has_a_meaning(code in any::<u8>()) {
        prop_assert!(!error_meaning(code).is_empty());
        prop_assert!(!alarm_meaning(code).is_empty());
    }
}
