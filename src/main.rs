use std::process::ExitCode;

use clap::Parser;

use ctrvs::cli::{Cli, Command};
use ctrvs::commands::{self, check_config, config_or_exit};

fn main() -> ExitCode {
    let cli = Cli::parse();
    if cli.print_config_template {
        print!("{}", ctrvs::config::TEMPLATE);
        return ExitCode::SUCCESS;
    }
    match cli.command {
        Some(Command::CheckConfig { path }) => check_config::run(&path),
        Some(Command::Render { out, n, seed }) => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => commands::render::run(&config, &out, n, seed),
            Err(code) => code,
        },
        Some(Command::Hw { action }) => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => commands::hw::run(&config, &action),
            Err(code) => code,
        },
        Some(Command::Keys { json }) => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => commands::keys::run(&config, json),
            Err(code) => code,
        },
        Some(Command::Sim(args)) => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => commands::sim::run(&config, &args),
            Err(code) => code,
        },
        Some(Command::Detect {
            paths,
            method,
            overlay,
            eval,
            n,
            seed,
            json,
        }) => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => {
                let args = commands::detect::DetectArgs {
                    paths,
                    method,
                    overlay,
                    eval,
                    n,
                    seed,
                    json,
                };
                commands::detect::run(&config, &args)
            }
            Err(code) => code,
        },
        Some(Command::Report { run, out }) => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => commands::report::run(&config, &run, &out),
            Err(code) => code,
        },
        None => match config_or_exit(cli.config.as_deref()) {
            Ok(config) => commands::console::run(&config),
            Err(code) => code,
        },
    }
}
