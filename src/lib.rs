//! ctrvs: model-free visual servoing of concentric tube robots, after
//! Wu et al., "Safety-Enhanced Model-Free Visual Servoing for Continuum
//! Tubular Robots Through Singularity Avoidance in Confined Environments",
//! IEEE Access 2019.
//!
//! The crate is laid out by responsibility; see the README's architecture
//! section for the data flow and the safety invariants.

#![deny(clippy::unwrap_used)]

pub mod cli;
pub mod commands;
pub mod config;
pub mod hw;
pub mod image_file;
pub mod keymap;
pub mod locks;
pub mod outfile;
pub mod record;
pub mod report;
pub mod runtime;
pub mod servo;
pub mod sim;
pub mod stdio;
pub mod study;
pub mod textfile;
pub mod trace;
pub mod tui;
pub mod units;
pub mod vision;
