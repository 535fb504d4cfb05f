use std::process::ExitCode;

use clap::Parser;

use ctrvs::cli::{Cli, Command};
use ctrvs::commands::{self, check_config, config_or_exit};
use ctrvs::config::Config;

fn main() -> ExitCode {
    // FFmpeg, under OpenCV's video backend, logs decoder errors to stderr
    // (a stream joined mid-GOP, a lost packet), i.e. over the console's
    // screen. OpenCV reads this variable once, when it first loads FFmpeg;
    // -8 is FFmpeg's AV_LOG_QUIET. Set here, before any thread exists (the
    // only time changing the environment is sound), unless the user chose
    // a level of their own to debug a camera.
    if std::env::var_os("OPENCV_FFMPEG_LOGLEVEL").is_none() {
        // SAFETY: no other thread runs yet, so none can read the
        // environment while it changes.
        unsafe { std::env::set_var("OPENCV_FFMPEG_LOGLEVEL", "-8") };
    }
    // Every command: OpenCV and GStreamer write nothing of their own to the
    // terminal; our errors are one line.
    ctrvs::hw::camera::silence_opencv_logs();
    let cli = Cli::parse();
    let code = if cli.print_config_template {
        ctrvs::stdio::out!("{}", ctrvs::config::TEMPLATE);
        ExitCode::SUCCESS
    } else {
        command(cli)
    };
    // A report that could not be written (other than to a closed pipe) is a
    // failure even when the command itself succeeded.
    if code == ExitCode::SUCCESS && ctrvs::stdio::failed() {
        return ExitCode::FAILURE;
    }
    code
}

/// Runs the command line's subcommand, or the console.
fn command(cli: Cli) -> ExitCode {
    match cli.command {
        // check-config reads the file it is given, not --config.
        Some(Command::CheckConfig { path }) => check_config::run(&path),
        command => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => run(&config, command),
            Err(code) => code,
        },
    }
}

/// Runs a subcommand (or the console, for none) with the loaded config.
fn run(config: &Config, command: Option<Command>) -> ExitCode {
    match command {
        None => commands::console::run(config),
        Some(Command::CheckConfig { path }) => check_config::run(&path),
        Some(Command::Render { out, n, seed }) => commands::render::run(config, &out, n, seed),
        Some(Command::Hw { action }) => commands::hw::run(config, &action),
        Some(Command::Keys { json }) => commands::keys::run(config, json),
        Some(Command::Sim(args)) => commands::sim::run(config, &args),
        Some(Command::Detect {
            paths,
            method,
            overlay,
            eval,
            n,
            seed,
            json,
        }) => {
            let args = commands::detect::DetectArgs {
                paths,
                method,
                overlay,
                eval,
                n,
                seed,
                json,
            };
            commands::detect::run(config, &args)
        }
        Some(Command::Report { run, out }) => commands::report::run(config, &run, &out),
    }
}
