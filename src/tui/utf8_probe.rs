//! Asks the terminal itself whether it decodes UTF-8, for `[console]
//! glyphs = "auto"` when the locale does not say (`ui::theme::ascii_only`).
//! The locale describes the server; over SSH the terminal is on another
//! machine, and a Latin-1 one (screen without `-U`, PuTTY set to
//! ISO-8859-1) shows every box-drawing line as stray characters.

use std::io::Write;

use crossterm::cursor::{MoveTo, position};
use crossterm::style::Print;

/// Prints "é" (two bytes in UTF-8) at the top left of the screen and reads
/// the cursor's column back (a DSR query, which every VT100-style terminal
/// answers): column 1 means the two bytes were one character, column 2 that
/// the terminal took them as two (Latin-1 and the like). Then blanks them.
/// `None` when the terminal does not answer (crossterm waits up to 2 s).
/// Call in raw mode, before the console's own event stream starts.
pub fn terminal_decodes_utf8(out: &mut impl Write) -> Option<bool> {
    crossterm::execute!(out, MoveTo(0, 0), Print('\u{e9}')).ok()?;
    let answer = position().ok();
    let _ = crossterm::execute!(out, MoveTo(0, 0), Print("  "), MoveTo(0, 0));
    answer.map(|(column, _)| column == 1)
}
