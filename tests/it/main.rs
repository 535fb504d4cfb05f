//! The integration tests, in one binary so that OpenCV and the crate are
//! linked once instead of once per file (issue #13: the test command took
//! 34.5 min on a fresh 2-core machine with 27 binaries). One module per
//! former file; run one with `cargo test --test it MODULE::`.
//!
//! The tests that run the real console in tmux and the one that installs
//! the process-wide panic hook live in their own binary,
//! `tests/console_smoke.rs`: they own the terminal, the panic hook and both
//! cores while they run.

#[cfg(unix)]
mod fake_grbl;
mod support;

mod bad_input_files;
mod camera_stream;
mod cli_foundation;
mod config_bad_input;
mod config_files;
mod config_values_never_panic;
mod console_e2e;
mod console_report;
mod grbl_cli;
mod grbl_driver;
mod grbl_latency;
mod grbl_link;
mod grbl_parser_props;
mod grbl_real;
mod keymap_files;
mod module_layers;
mod safety_invariants;
mod servo_contact;
mod servo_jacobian;
mod servo_plant;
mod servo_pso;
mod sim_plant;
mod study_cli;
mod study_confined;
mod study_noise;
mod study_oracle;
mod study_singular3;
mod tui_app;
mod tui_snapshots;
mod vision_cli;
mod vision_detect;
mod vision_eval;
mod vision_robustness;
mod vision_tracked;
