//! Command-line interface (clap). `ctrvs` with no subcommand opens the console.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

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
    /// Headless studies of the paper on the mock rig: noise, confined, singular3.
    Sim(crate::commands::sim::SimArgs),
    /// Detect the laser marker in images, folders or videos (one JSON line per
    /// frame), or evaluate the detectors on a labelled set (a Table 1).
    Detect {
        /// Image files, folders of images, or video files.
        paths: Vec<PathBuf>,
        /// intensity-gradient | intensity | mr | bd, or all (with --eval only).
        /// Default: [detector].method of the config.
        #[arg(long, value_name = "METHOD")]
        method: Option<String>,
        /// Write annotated PNGs here (with --eval: the failures only).
        #[arg(long, value_name = "DIR")]
        overlay: Option<PathBuf>,
        /// Evaluate on DIR (images + labels.csv) or on `synthetic` frames.
        #[arg(long, value_name = "DIR|synthetic")]
        eval: Option<String>,
        /// Number of synthetic frames (with --eval synthetic).
        #[arg(long, default_value_t = 2000)]
        n: u64,
        /// Seed of the synthetic set (with --eval synthetic).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// With --eval: one JSON line per method instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Print the effective key bindings of the console.
    Keys {
        /// As JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Plot a console run log: trajectory with Jacobian ellipses, cond,
    /// feature error and motor increments per servo run (PNG and SVG).
    Report {
        /// The run log (runs/run-*.csv).
        run: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
    /// Motor controller bring-up: ports, status, jog, stop, unlock.
    Hw {
        #[command(subcommand)]
        action: crate::commands::hw::HwAction,
    },
}
