//! The rules for output files, shared by `report`, `sim`, `detect` and the
//! studies: [`prepare_out_dir`] checks an output folder before any work is
//! done, [`file_name_part`] makes data (a law name from a run log, a file
//! name from labels.csv) safe inside a file name, and every file is written
//! by [`write_output`], whose error is one line naming the path.

use std::path::Path;

use anyhow::{Result, anyhow};

/// Longest piece of a file name taken from data, characters.
const MAX_NAME_PART: usize = 80;

/// An output folder that cannot be used; the message names it (one line).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct UnusableOutDir(pub String);

/// Creates `dir` if needed and checks that files can be written in it, so
/// that a bad `--out` is refused before a long study or evaluation runs
/// rather than after.
pub fn prepare_out_dir(dir: &Path) -> Result<(), UnusableOutDir> {
    let shown = dir.display();
    if dir.exists() && !dir.is_dir() {
        return Err(UnusableOutDir(format!("{shown}: not a folder")));
    }
    let lower = |e: std::io::Error| e.to_string().to_lowercase();
    std::fs::create_dir_all(dir)
        .map_err(|e| UnusableOutDir(format!("cannot create folder {shown}: {}", lower(e))))?;
    // Permissions alone do not tell (root, read-only mounts): try it.
    let probe = dir.join(format!(".ctrvs-write-test-{}", std::process::id()));
    std::fs::File::create(&probe)
        .map_err(|e| UnusableOutDir(format!("cannot write in {shown}: {}", lower(e))))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// `text` as a safe piece of a file name: ASCII letters, digits, `-`, `_`
/// and `.` are kept, anything else (path separators, spaces, control
/// characters) becomes `_`, as does a leading `.` (no `..`, no hidden
/// files); at most [`MAX_NAME_PART`] characters, never empty.
pub fn file_name_part(text: &str) -> String {
    let mut out: String = text
        .chars()
        .take(MAX_NAME_PART)
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() || out.starts_with('.') {
        out.replace_range(..out.find(|c| c != '.').unwrap_or(out.len()), "_");
    }
    out
}

/// Writes `bytes` to `path`; the error names the path (one line).
pub fn write_output(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| {
        anyhow!(
            "cannot write {}: {}",
            path.display(),
            e.to_string().to_lowercase()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_name_parts_cannot_leave_the_folder_or_hide() {
        assert_eq!(file_name_part("jo-cn"), "jo-cn");
        assert_eq!(file_name_part("../../x/y"), "__.._x_y");
        assert_eq!(file_name_part(".."), "_");
        assert_eq!(file_name_part(".hidden"), "_hidden");
        assert_eq!(file_name_part(""), "_");
        assert_eq!(file_name_part("a b\\c\n\u{1b}[31m"), "a_b_c___31m");
        assert_eq!(file_name_part("a.png"), "a.png");
        assert_eq!(file_name_part(&"x".repeat(500)).len(), MAX_NAME_PART);
    }

    #[test]
    fn an_output_path_that_is_a_file_is_refused_with_its_name() {
        let dir = tempfile::tempdir().expect("tmp");
        let file = dir.path().join("f");
        std::fs::write(&file, "x").expect("write");
        let e = prepare_out_dir(&file).expect_err("a file");
        assert_eq!(e.0, format!("{}: not a folder", file.display()));
        let e = prepare_out_dir(&file.join("sub")).expect_err("under a file");
        assert!(e.0.starts_with("cannot create folder "), "{e}");
        prepare_out_dir(&dir.path().join("new/sub")).expect("creatable");
        assert_eq!(
            std::fs::read_dir(dir.path().join("new/sub"))
                .expect("ls")
                .count(),
            0
        );
    }
}
