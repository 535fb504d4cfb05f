//! `ctrvs-stop [--config PATH]`: the smallest possible process that stops
//! the GRBL controller. Same effect as `ctrvs hw stop`, without the main
//! binary's start-up cost (it does not load the camera/UI libraries), for
//! a bench E-stop script or a foot pedal bound to a command.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let mut config: Option<PathBuf> = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--config" => config = args.next().map(PathBuf::from),
            "-h" | "--help" => {
                ctrvs::stdio::outln!(
                    "usage: ctrvs-stop [--config PATH]   (stops the GRBL controller of [motors])"
                );
                return ExitCode::SUCCESS;
            }
            other => {
                ctrvs::stdio::errln!("ctrvs-stop: unexpected argument `{other}`");
                return ExitCode::from(2);
            }
        }
    }
    match ctrvs::commands::config_or_exit(config.as_deref()) {
        Ok(c) => ctrvs::commands::hw::run(&c, &ctrvs::commands::hw::HwAction::Stop),
        Err(code) => code,
    }
}
