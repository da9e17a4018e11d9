//! The fuzzers' inputs replayed (`fuzz/corpus/TARGET/`: the seeds, `seed_*`, valid files that
//! load, and what `make fuzz` kept;
//! `fuzz/crashes/TARGET/`: every crash it found, once mended): each loader returns, with its data
//! or an error, for every one of them, through the same code the fuzz harness runs
//! (`fuzz/src/targets.rs`). A panic here is a crash found again, even one the loader catches
//! itself: the fuzz build aborts on every panic, so a caught one is still a crash there.

#[path = "../fuzz/src/targets.rs"]
mod targets;

use std::cell::Cell;
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

thread_local! {
    /// Panics on this thread so far, caught or not.
    static PANICS: Cell<u32> = const { Cell::new(0) };
}

/// Count every panic on its thread, then report it as the default hook does.
fn count_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            PANICS.with(|p| p.set(p.get() + 1));
            default(info);
        }));
    });
}

#[test]
fn every_kept_input_of_every_target_loads_or_is_refused() {
    count_panics();
    let base = Path::new(ROOT).join("tests/fixtures/fuzz/base");
    for (target, _) in targets::TARGETS {
        let dir = targets::workdir(target, &base);
        let mut seeds = 0;
        for folder in ["corpus", "crashes"] {
            let Ok(entries) = std::fs::read_dir(Path::new(ROOT).join("fuzz").join(folder).join(target)) else {
                continue;
            };
            for entry in entries.flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                if name.starts_with('.') || name == "README.txt" {
                    continue;
                }
                let data = std::fs::read(entry.path()).unwrap();
                let before = PANICS.with(Cell::get);
                let outcome = std::panic::catch_unwind(|| targets::run(target, &dir, &data));
                assert!(outcome.is_ok(), "{target}: fuzz/{folder}/{target}/{name} panics");
                assert_eq!(PANICS.with(Cell::get), before, "{target}: fuzz/{folder}/{target}/{name} panics (caught)");
                // The seeds are valid files: the target reaches past the loader's first check.
                if name.starts_with("seed_") {
                    assert_eq!(outcome.ok(), Some(true), "{target}: the seed fuzz/{folder}/{target}/{name} is refused");
                }
                if folder == "corpus" {
                    seeds += 1;
                }
            }
        }
        assert!(seeds > 0, "{target}: no corpus in fuzz/corpus/{target}/");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
