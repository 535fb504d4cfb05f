//! The console in plain ASCII, for terminals that do not speak UTF-8 (a
//! Latin-1 PuTTY or xterm, a serial VT220): there every box-drawing line,
//! bar and braille dot arrives as two or three bytes that the terminal
//! shows as as many wrong characters, and the layout falls apart.
//!
//! Rather than teach every panel two alphabets, the finished screen is
//! rewritten cell by cell: each glyph becomes one ASCII character of the
//! same width, so the layout stays exactly as drawn.

use ratatui::buffer::Buffer;

/// Rewrites every non-ASCII glyph of `buf` as one ASCII character.
pub fn asciify(buf: &mut Buffer) {
    for cell in &mut buf.content {
        let mut chars = cell.symbol().chars();
        let (Some(c), None) = (chars.next(), chars.next()) else {
            if !cell.symbol().is_ascii() {
                cell.set_char('?');
            }
            continue;
        };
        if c.is_ascii() {
            continue;
        }
        if c == '▀' {
            // The camera's half block: the upper pixel's colour fills the
            // cell (half the rows, but the image stays an image).
            let top = cell.fg;
            cell.set_char(' ').set_bg(top);
            continue;
        }
        cell.set_char(ascii_for(c));
    }
}

/// One ASCII character that stands for `c` on screen.
fn ascii_for(c: char) -> char {
    match c {
        '─' | '━' | '═' | '┄' | '┅' | '┈' | '┉' | '╌' | '╍' => '-',
        '│' | '┃' | '║' | '┆' | '┇' | '┊' | '┋' | '╎' | '╏' => '|',
        '\u{2500}'..='\u{257f}' => '+',
        // Bars, the sparkline's levels and the joints' track.
        '▁' | '▂' => '_',
        '▃' | '▄' | '▅' => '=',
        '█' | '▆' | '▇' | '▉' | '▊' | '▋' | '▌' | '▓' => '#',
        // Under half a cell of bar reads as the track it ends in.
        '▏' | '▎' | '▍' | '░' => '.',
        '▒' => ':',
        '\u{2580}'..='\u{259f}' => '#',
        '\u{2800}' => ' ',
        '\u{2801}'..='\u{28ff}' => '.',
        '·' => '-',
        '…' => '.',
        'κ' => 'k',
        'µ' => 'u',
        '±' => '~',
        '°' => 'o',
        '—' | '–' => '-',
        '←' => '<',
        '→' => '>',
        '↑' => '^',
        '↓' => 'v',
        _ => '?',
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::layout::Rect;
    use ratatui::style::Color;

    #[test]
    fn every_glyph_becomes_one_ascii_character() {
        let mut buf = Buffer::empty(Rect::new(0, 0, 12, 1));
        buf.set_string(0, 0, "┌─┐│ ▁█⠿· κé", ratatui::style::Style::default());
        asciify(&mut buf);
        let line: String = buf.content.iter().map(|c| c.symbol()).collect();
        assert_eq!(line, "+-+| _#.- k?");
        assert!(line.is_ascii());
    }

    #[test]
    fn a_half_block_keeps_the_upper_pixels_colour() {
        let mut buf = Buffer::empty(Rect::new(0, 0, 1, 1));
        buf[(0, 0)]
            .set_symbol("▀")
            .set_fg(Color::Rgb(200, 10, 10))
            .set_bg(Color::Rgb(0, 0, 90));
        asciify(&mut buf);
        let cell = &buf[(0, 0)];
        assert_eq!(cell.symbol(), " ");
        assert_eq!(cell.bg, Color::Rgb(200, 10, 10));
    }
}
