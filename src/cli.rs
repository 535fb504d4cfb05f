//! Command-line interface (clap). `ctrvs` with no subcommand opens the console.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Where the default config lives, relative to the working directory.
pub const DEFAULT_CONFIG: &str = "config/default.toml";

#[derive(Debug, Parser)]
#[command(
    name = "ctrvs",
    version,
    about = "Operator console and toolkit for model-free visual servoing of concentric tube robots",
    long_about = "Operator console and toolkit for model-free visual servoing of concentric tube robots \
                  (Wu et al., IEEE Access 2019). Without a subcommand it opens the console; with no \
                  hardware configured it runs on the mock rig (simulated CTR + synthetic endoscope)."
)]
pub struct Cli {
    /// Config file; defaults to config/default.toml when it exists, else built-in defaults.
    #[arg(long, global = true, value_name = "PATH")]
    pub config: Option<PathBuf>,

    /// Print a documented config file with every default, then exit.
    #[arg(long)]
    pub print_config_template: bool,

    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate a config file and print the effective configuration.
    CheckConfig {
        /// The config file to check.
        path: PathBuf,
    },
    /// Write synthetic endoscope frames (PNG) and their labels.csv.
    Render {
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Number of frames.
        #[arg(long, default_value_t = 10)]
        n: u64,
        /// Seed of the scene and of the random joint poses.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Print the effective key bindings of the console.
    Keys {
        /// As JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}
