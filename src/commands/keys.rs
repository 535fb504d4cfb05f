//! `ctrvs keys [--json]`: print the effective key bindings (the default
//! keymap with `[console] keymap` merged over it).

use std::path::Path;
use std::process::ExitCode;

use super::EXIT_BAD_INPUT;
use crate::config::Config;
use crate::keymap::{Keymap, KeymapError};

/// Loads the keymap the console would use with this config.
pub fn keymap_for(config: &Config) -> Result<Keymap, KeymapError> {
    if config.console.keymap.is_empty() {
        Keymap::default_keymap()
    } else {
        Keymap::load(Path::new(&config.console.keymap))
    }
}

pub fn run(config: &Config, json: bool) -> ExitCode {
    let keymap = match keymap_for(config) {
        Ok(k) => k,
        Err(e) => {
            crate::stdio::errln!("ctrvs: keymap: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let bindings = keymap.bindings();
    // A closed pipe (`ctrvs keys | head`) ends the listing quietly.
    if json {
        match serde_json::to_string_pretty(&bindings) {
            Ok(text) => crate::stdio::outln!("{text}"),
            Err(e) => {
                crate::stdio::errln!("ctrvs: {e}");
                return ExitCode::FAILURE;
            }
        }
    } else {
        crate::stdio::outln!("{:<9} {:<10} {:<18} description", "mode", "key", "action");
        for b in bindings {
            crate::stdio::outln!("{:<9} {:<10} {:<18} {}", b.scope, b.key, b.action, b.desc);
        }
    }
    ExitCode::SUCCESS
}
