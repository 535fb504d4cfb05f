//! One module per subcommand; each returns the process exit code.

pub mod check_config;
pub mod console;
pub mod hw;
pub mod keys;
pub mod render;
pub mod report;
pub mod sim;

use std::path::Path;
use std::process::ExitCode;

use crate::config::{Config, DEFAULT_CONFIG, load_config};

/// Exit code for bad input (config, arguments, files).
pub const EXIT_BAD_INPUT: u8 = 2;

/// Loads `--config`, or config/default.toml when present, or the built-in
/// defaults; prints the one-line error and returns the exit code on failure.
pub fn config_or_exit(path: Option<&Path>) -> Result<Config, ExitCode> {
    let chosen = path.map(Path::to_path_buf).or_else(|| {
        let default = Path::new(DEFAULT_CONFIG);
        default.exists().then(|| default.to_path_buf())
    });
    match chosen {
        None => Ok(Config::default()),
        Some(p) => load_config(&p).map_err(|e| {
            crate::stdio::errln!("ctrvs: {e}");
            ExitCode::from(EXIT_BAD_INPUT)
        }),
    }
}
pub mod detect;
