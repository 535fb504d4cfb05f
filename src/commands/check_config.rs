//! `ctrvs check-config PATH`: validate and print the effective config.
//!
//! A config passes only if the console could start with it, so the keymap
//! it names is loaded too (a missing keymap, or one without a STOP key,
//! would otherwise pass here and then refuse to start the console).

use std::path::Path;
use std::process::ExitCode;

use super::EXIT_BAD_INPUT;
use super::keys::keymap_for;
use crate::config::{error_at_key, load_config};

pub fn run(path: &Path) -> ExitCode {
    let config = match load_config(path) {
        Ok(c) => c,
        Err(e) => {
            crate::stdio::errln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    if let Err(e) = keymap_for(&config) {
        crate::stdio::errln!("{}", error_at_key(path, "console.keymap", e.to_string()));
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    match toml::to_string(&config) {
        Ok(text) => {
            crate::stdio::outln!("# effective configuration of {}", path.display());
            crate::stdio::out!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            crate::stdio::errln!("ctrvs: cannot print the effective config: {e}");
            ExitCode::FAILURE
        }
    }
}
