//! Bounded reading of the text files an operator hands us (configs,
//! keymaps, labels, run logs).
//!
//! `std::fs::read_to_string` reads until the file ends, so `/dev/zero` or
//! `/dev/urandom` given as a config exhausts memory or hangs (safety
//! invariant 4). Every text input goes through [`read_bounded`] instead: it
//! refuses what is not a regular file and reads at most `limit` bytes.

use std::io::Read;
use std::path::Path;

/// Largest config or keymap file accepted (the documented template is ~20 KiB).
pub const CONFIG_MAX_BYTES: u64 = 1024 * 1024;
/// Largest labels.csv or run log accepted (a day of logging at 30 Hz is ~100 MiB).
pub const DATA_MAX_BYTES: u64 = 512 * 1024 * 1024;

/// Why a text file was refused; `Display` is one line without the path
/// (callers put the path in front, in their own message format).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TextFileError {
    #[error("cannot read: {0}")]
    Io(String),
    #[error("not a regular file")]
    NotAFile,
    #[error("larger than {limit} bytes; refused")]
    TooLarge { limit: u64 },
    #[error("not UTF-8 text")]
    NotUtf8,
}

/// Reads a regular file of at most `limit` bytes as UTF-8 text.
pub fn read_bounded(path: &Path, limit: u64) -> Result<String, TextFileError> {
    let io = |e: std::io::Error| TextFileError::Io(e.to_string().to_lowercase());
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(TextFileError::NotAFile);
    }
    if meta.len() > limit {
        return Err(TextFileError::TooLarge { limit });
    }
    // The length can change between the check and the read (a growing log):
    // read one byte past the limit to notice.
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(TextFileError::TooLarge { limit });
    }
    String::from_utf8(bytes).map_err(|_| TextFileError::NotUtf8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_small_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("a.toml");
        std::fs::write(&p, "x = 1\n").expect("write");
        assert_eq!(read_bounded(&p, 100).as_deref(), Ok("x = 1\n"));
    }

    #[test]
    fn refuses_devices_directories_large_and_binary_files() {
        assert_eq!(
            read_bounded(Path::new("/dev/zero"), 100),
            Err(TextFileError::NotAFile)
        );
        let dir = tempfile::tempdir().expect("tempdir");
        assert_eq!(read_bounded(dir.path(), 100), Err(TextFileError::NotAFile));
        let big = dir.path().join("big");
        std::fs::write(&big, vec![b'a'; 101]).expect("write");
        assert_eq!(
            read_bounded(&big, 100),
            Err(TextFileError::TooLarge { limit: 100 })
        );
        let bin = dir.path().join("bin");
        std::fs::write(&bin, [0xff, 0xfe, 0x00]).expect("write");
        assert_eq!(read_bounded(&bin, 100), Err(TextFileError::NotUtf8));
    }
}
