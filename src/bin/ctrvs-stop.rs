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
        // An E-stop must never report a stop it did not make: the mock rig
        // lives inside each console process, out of this one's reach (a
        // pedal script run without the bench's --config would otherwise
        // print "stop confirmed" while a console went on).
        Ok(c) if c.motors.driver == ctrvs::config::MotorDriver::Mock => {
            ctrvs::stdio::errln!(
                "ctrvs-stop: the config's motors are the mock rig (driver = \"mock\"): no controller to stop; \
                 pass the bench's --config (a mock console stops on its STOP key)"
            );
            ExitCode::from(ctrvs::commands::EXIT_BAD_INPUT)
        }
        Ok(c) => ctrvs::commands::hw::run(&c, &ctrvs::commands::hw::HwAction::Stop),
        Err(code) => code,
    }
}
