//! The README's module picture, checked: every `crate::ROOM` a room's source
//! names must be in a layer below its own. A new import that points upward
//! (runtime using tui, servo using hw) fails here with the file that has it.

use std::path::{Path, PathBuf};

/// The layers of the README's architecture section, top first.
const LAYERS: &[&[&str]] = &[
    &["cli"],
    &["commands"],
    &["tui"],
    &["runtime", "report"],
    &["study"],
    &["servo", "vision", "hw", "record", "keymap"],
    &["sim"],
    &["config"],
    &[
        "units",
        "locks",
        "textfile",
        "trace",
        "outfile",
        "stdio",
        "image_file",
    ],
];

fn layer_of(room: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&room))
}

/// The `.rs` files of a room: `src/ROOM.rs` and everything under `src/ROOM/`.
fn files_of(room: &str) -> Vec<PathBuf> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut out = Vec::new();
    let file = src.join(format!("{room}.rs"));
    if file.is_file() {
        out.push(file);
    }
    let mut dirs = vec![src.join(room)];
    while let Some(d) = dirs.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out
}

/// Every room named as `crate::NAME` in `text`.
fn rooms_named(text: &str) -> Vec<String> {
    text.match_indices("crate::")
        .map(|(i, m)| {
            text[i + m.len()..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect::<String>()
        })
        .filter(|n| !n.is_empty())
        .collect()
}

#[test]
fn every_room_imports_only_rooms_below_it() {
    let mut upward = Vec::new();
    for (level, rooms) in LAYERS.iter().enumerate() {
        for room in *rooms {
            let files = files_of(room);
            assert!(!files.is_empty(), "room {room} has no source files");
            for f in files {
                let text = std::fs::read_to_string(&f).expect("read source");
                for named in rooms_named(&text) {
                    if named == *room {
                        continue;
                    }
                    match layer_of(&named) {
                        Some(l) if l > level => {}
                        Some(_) => upward.push(format!("{} uses crate::{named}", f.display())),
                        None => upward.push(format!(
                            "{} uses crate::{named}, which is in no layer of the README picture",
                            f.display()
                        )),
                    }
                }
            }
        }
    }
    assert!(
        upward.is_empty(),
        "imports against the layers:\n{}",
        upward.join("\n")
    );
}

#[test]
fn every_room_of_the_crate_is_in_the_picture() {
    let lib = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs"))
        .expect("lib.rs");
    let rooms: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';'))
        .collect();
    assert!(rooms.len() > 10, "{rooms:?}");
    for room in rooms {
        assert!(
            layer_of(room).is_some(),
            "src/{room} is missing from LAYERS"
        );
    }
}
