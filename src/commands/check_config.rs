//! `ctrvs check-config PATH`: validate and print the effective config.

use std::path::Path;
use std::process::ExitCode;

use super::EXIT_BAD_INPUT;
use crate::config::load_config;

pub fn run(path: &Path) -> ExitCode {
    let config = match load_config(path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    match toml::to_string(&config) {
        Ok(text) => {
            println!("# effective configuration of {}", path.display());
            print!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("ctrvs: cannot print the effective config: {e}");
            ExitCode::FAILURE
        }
    }
}
