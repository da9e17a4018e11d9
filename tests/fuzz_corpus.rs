//! The fuzzers' inputs replayed (`fuzz/corpus/TARGET/`: the seeds, `seed_*`, valid files that
//! load, and what `make fuzz` kept;
//! `fuzz/crashes/TARGET/`: every crash it found, once mended): each loader returns, with its data
//! or an error, for every one of them, through the same code the fuzz harness runs
//! (`fuzz/src/targets.rs`). A panic here is a crash found again.

#[path = "../fuzz/src/targets.rs"]
mod targets;

use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

#[test]
fn every_kept_input_of_every_target_loads_or_is_refused() {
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
                let outcome = std::panic::catch_unwind(|| targets::run(target, &dir, &data));
                assert!(outcome.is_ok(), "{target}: fuzz/{folder}/{target}/{name} panics");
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
