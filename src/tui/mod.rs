//! The ratatui front end: a pure [`app::App`] state machine, the terminal
//! event loop ([`event`]) and one file per panel ([`ui`]).

pub mod app;
pub mod event;
pub mod ui;
pub mod utf8_probe;
