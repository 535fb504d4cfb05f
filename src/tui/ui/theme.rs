//! A 16-colour-safe theme for the panels (only the basic ANSI colours,
//! which every SSH terminal has) that honours NO_COLOR by falling back to
//! modifiers alone, and the colour depth of the camera image, which needs
//! far more than 16 colours for tissue to be told apart.

use ratatui::style::{Color, Modifier, Style};

use crate::config::CameraColors;

/// How the camera image is coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageDepth {
    /// 24-bit RGB cells.
    TrueColor,
    /// The xterm 256-colour palette (6x6x6 cube and grey ramp).
    Ansi256,
    /// The 16 basic colours.
    Basic16,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Theme {
    pub color: bool,
    pub image: ImageDepth,
}

impl Theme {
    /// Colour unless NO_COLOR is set (to anything non-empty, per
    /// no-color.org); the image depth from `setting`, where `auto` means
    /// 24-bit when the terminal says so (`COLORTERM` = `truecolor` or
    /// `24bit`, as xterm, tmux, kitty, WezTerm, Windows Terminal and iTerm2
    /// set it) and 256 colours otherwise.
    pub fn from_env(setting: CameraColors) -> Self {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        Self::new(
            var("NO_COLOR").is_some(),
            var("COLORTERM").as_deref(),
            setting,
        )
    }

    /// [`Theme::from_env`] on given values (tests).
    pub fn new(no_color: bool, colorterm: Option<&str>, setting: CameraColors) -> Self {
        let image = match setting {
            CameraColors::TrueColor => ImageDepth::TrueColor,
            CameraColors::Ansi256 => ImageDepth::Ansi256,
            CameraColors::Basic16 => ImageDepth::Basic16,
            CameraColors::Auto => match colorterm {
                Some("truecolor" | "24bit") => ImageDepth::TrueColor,
                _ => ImageDepth::Ansi256,
            },
        };
        Theme {
            color: !no_color,
            image,
        }
    }

    pub const PLAIN: Theme = Theme {
        color: false,
        image: ImageDepth::Basic16,
    };

    fn fg(self, c: Color) -> Style {
        if self.color {
            Style::default().fg(c)
        } else {
            Style::default()
        }
    }

    pub fn title(self) -> Style {
        Style::default().add_modifier(Modifier::BOLD)
    }
    pub fn dim(self) -> Style {
        if self.color {
            Style::default().fg(Color::DarkGray)
        } else {
            Style::default().add_modifier(Modifier::DIM)
        }
    }
    pub fn good(self) -> Style {
        self.fg(Color::Green)
    }
    /// Black on yellow, not yellow text: yellow on the terminal's own
    /// background is faint on a light theme (xterm's default), and what
    /// this style says (STOP and its reason) must read on any.
    pub fn warn(self) -> Style {
        let s = Style::default().add_modifier(Modifier::BOLD);
        if self.color {
            s.fg(Color::Black).bg(Color::Yellow)
        } else {
            s
        }
    }
    pub fn bad(self) -> Style {
        self.fg(Color::Red).add_modifier(Modifier::BOLD)
    }
    pub fn accent(self) -> Style {
        self.fg(Color::Cyan)
    }
    /// The mode word: reverse video, red when stopped.
    pub fn mode(self, stopped: bool) -> Style {
        let s = Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD);
        if self.color && stopped {
            s.fg(Color::Red)
        } else {
            s
        }
    }
    pub fn color_of(self, c: Color) -> Color {
        if self.color { c } else { Color::Reset }
    }
}
