//! The committed figures in `docs/figures/` are what `reproduce all` writes today: regenerate
//! them into a temporary directory and compare the numbers behind them (`numbers.txt`) with the
//! committed text, and every committed PNG's dimensions with the regenerated one's.
//!
//! After a change that moves a number, refresh the folder with
//! `cargo run --release -p lab --bin reproduce -- all --out docs/figures`.

use std::path::{Path, PathBuf};

use lab::figures::{numbers_text, reproduce, FIGURES, NUMBERS_FILE};

fn committed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("docs")
        .join("figures")
}

/// Width and height from a PNG's IHDR chunk (bytes 16..24, big-endian).
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        b.len() > 24 && b.starts_with(b"\x89PNG\r\n\x1a\n") && &b[12..16] == b"IHDR",
        "{} is not a PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn committed_figures_are_what_reproduce_writes() {
    let tmp = std::env::temp_dir().join(format!("lab-figures-{}", std::process::id()));
    let reports: Vec<_> = FIGURES
        .iter()
        .map(|id| reproduce(id, &tmp).unwrap_or_else(|e| panic!("{id}: {e}")))
        .collect();
    let fresh = numbers_text(&reports);
    let dir = committed();
    let old = std::fs::read_to_string(dir.join(NUMBERS_FILE)).unwrap_or_default();
    let pngs: Vec<PathBuf> = reports
        .iter()
        .flat_map(|r| r.files.iter())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .cloned()
        .collect();
    let sizes: Vec<_> = pngs
        .iter()
        .map(|p| {
            let name = p.file_name().expect("a file name");
            (
                name.to_string_lossy().into_owned(),
                png_size(p),
                dir.join(name).is_file().then(|| png_size(&dir.join(name))),
            )
        })
        .collect();
    let _ = std::fs::remove_dir_all(&tmp);
    if old != fresh {
        // The first line that differs, not two pages of text.
        let (i, (was, now)) = old
            .lines()
            .chain(std::iter::repeat("<end>"))
            .zip(fresh.lines().chain(std::iter::repeat("<end>")))
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .expect("texts differ, so some line does");
        panic!(
            "docs/figures/numbers.txt differs from what reproduce prints today (line {}):\n  \
             committed: {was}\n  today:     {now}\nregenerate with `reproduce all --out docs/figures`",
            i + 1
        );
    }
    assert_eq!(pngs.len(), FIGURES.len(), "one PNG per figure");
    for (name, new, old) in sizes {
        assert_eq!(
            old,
            Some(new),
            "docs/figures/{name}: committed size vs regenerated"
        );
    }
}
