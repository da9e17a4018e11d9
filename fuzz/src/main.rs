//! The AFL++ harness (`make fuzz`): `lightdepth-fuzz TARGET` runs one of [`targets::TARGETS`]
//! in-process on each input AFL++ gives it.

mod targets;

use std::path::Path;

fn main() {
    let target = std::env::args().nth(1).unwrap_or_default();
    if !targets::TARGETS.iter().any(|(t, _)| *t == target) {
        let names: Vec<&str> = targets::TARGETS.iter().map(|(t, _)| *t).collect();
        eprintln!("usage: lightdepth-fuzz TARGET, one of: {}", names.join(", "));
        std::process::exit(2);
    }
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/fuzz/base");
    let dir = targets::workdir(&target, &base);
    afl::fuzz!(|data: &[u8]| {
        let _ = targets::run(&target, &dir, data);
    });
}
