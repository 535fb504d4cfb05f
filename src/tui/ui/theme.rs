//! A 16-colour-safe theme for the panels (only the basic ANSI colours,
//! which every SSH terminal has) that honours NO_COLOR by falling back to
//! modifiers alone, and the colour depth of the camera image, which needs
//! far more than 16 colours for tissue to be told apart.

use ratatui::style::{Color, Modifier, Style};

use crate::config::{CameraColors, Glyphs};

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
    /// Draw in ASCII only (`ui::ascii`): the terminal does not speak UTF-8.
    pub ascii: bool,
}

impl Theme {
    /// Colour unless NO_COLOR is set (to anything non-empty, per
    /// no-color.org); the image depth from `setting`, where `auto` means
    /// 24-bit when the terminal says so (`COLORTERM` = `truecolor` or
    /// `24bit`, as xterm, tmux, kitty, WezTerm, Windows Terminal and iTerm2
    /// set it) and 256 colours otherwise.
    ///
    /// `probe_utf8` asks the terminal whether it decodes UTF-8 (`None`: no
    /// answer); it is called only when `glyphs` and the environment leave
    /// the question open ([`ascii_only`]).
    pub fn from_env(
        setting: CameraColors,
        glyphs: Glyphs,
        probe_utf8: impl FnOnce() -> Option<bool>,
    ) -> Self {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        let locale = var("LC_ALL")
            .or_else(|| var("LC_CTYPE"))
            .or_else(|| var("LANG"));
        Theme {
            ascii: ascii_only(
                glyphs,
                locale.as_deref(),
                var("TERM").as_deref(),
                probe_utf8,
            ),
            ..Self::new(
                var("NO_COLOR").is_some(),
                var("COLORTERM").as_deref(),
                setting,
            )
        }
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
            ascii: false,
        }
    }

    pub const PLAIN: Theme = Theme {
        color: false,
        image: ImageDepth::Basic16,
        ascii: false,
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

/// Whether to draw in ASCII only. `auto` does when the locale (the first
/// set of `LC_ALL`, `LC_CTYPE`, `LANG`, which SSH passes on from the
/// operator's machine) names a character set other than UTF-8, as
/// `en_US.ISO-8859-1` does, or when `TERM` is a DEC hardware terminal
/// (`vt52`, `vt100`, `vt220`, ...), which has no UTF-8. Otherwise it asks
/// the terminal (`probe_utf8`, skipped for `TERM=dumb`, which answers no
/// queries): an unset, `C` or even `UTF-8` locale describes the server,
/// not the terminal at the other end of the SSH link. A terminal that does
/// not answer keeps the box-drawing look: nearly every terminal today
/// speaks UTF-8.
pub fn ascii_only(
    setting: Glyphs,
    locale: Option<&str>,
    term: Option<&str>,
    probe_utf8: impl FnOnce() -> Option<bool>,
) -> bool {
    match setting {
        Glyphs::Unicode => false,
        Glyphs::Ascii => true,
        Glyphs::Auto => {
            let names_other_charset = locale
                .and_then(|l| l.split('@').next()?.split_once('.'))
                .is_some_and(|(_, charset)| {
                    let c = charset.to_ascii_lowercase().replace('-', "");
                    c != "utf8"
                });
            let term = term.map(str::to_ascii_lowercase);
            let term = term.as_deref();
            let dec_terminal = term.is_some_and(|t| t.starts_with("vt") && !t.starts_with("vte"));
            if names_other_charset || dec_terminal {
                true
            } else if term == Some("dumb") {
                false
            } else {
                probe_utf8() == Some(false)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_only_where_the_locale_or_terminal_says_no_utf8() {
        // The terminal, when asked, speaks UTF-8 / does not / does not answer.
        let (utf8, latin1, silent) = (|| Some(true), || Some(false), || None);
        let auto = |locale, term| ascii_only(Glyphs::Auto, locale, term, utf8);
        assert!(!auto(None, Some("xterm-256color")));
        assert!(!auto(Some("C"), Some("tmux-256color")));
        assert!(!auto(Some("en_US.UTF-8"), Some("xterm")));
        assert!(!auto(Some("de_DE.utf8@euro"), Some("linux")));
        assert!(!auto(Some("C.UTF-8"), Some("vte-256color")));
        assert!(auto(Some("en_US.ISO-8859-1"), Some("xterm")));
        assert!(auto(Some("de_DE.ISO8859-15@euro"), None));
        assert!(auto(Some("ja_JP.eucJP"), Some("xterm")));
        assert!(auto(Some("en_US.UTF-8"), Some("vt220")));
        assert!(auto(None, Some("vt100")));
        // The terminal's answer decides what the locale leaves open, and
        // overrides a UTF-8 locale: that one describes the server.
        assert!(ascii_only(Glyphs::Auto, None, Some("screen"), latin1));
        assert!(ascii_only(
            Glyphs::Auto,
            Some("en_US.UTF-8"),
            Some("xterm"),
            latin1
        ));
        assert!(!ascii_only(Glyphs::Auto, Some("C"), Some("xterm"), silent));
        let never = || -> Option<bool> { panic!("TERM=dumb answers no query") };
        assert!(!ascii_only(Glyphs::Auto, None, Some("dumb"), never));
        assert!(ascii_only(Glyphs::Ascii, Some("en_US.UTF-8"), None, utf8));
        assert!(!ascii_only(
            Glyphs::Unicode,
            Some("en_US.ISO-8859-1"),
            Some("vt100"),
            latin1
        ));
    }
}
