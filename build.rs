//! Picks Embree 3 or Embree 4, generates its bindings (bindgen over `ffi/embree.h`) and compiles
//! `ffi/shim.c`.
//!
//! The major version is the one whose headers are found (`embree4/rtcore.h` before
//! `embree3/rtcore.h` in EMBREE_INCLUDE_DIR, then the usual directories), or the one
//! `LIGHTDEPTH_EMBREE=3|4` asks for. Embree 4 builds get `--cfg embree4`. Missing prerequisites
//! end the build with a message that names the packages to install instead of a backtrace.

use std::path::{Path, PathBuf};
use std::process::exit;

const HEADER_HINT: &str = "install Embree's development package: `libembree-dev` on Debian or Ubuntu (Embree 3 \
                           on Debian 12, headers in /usr/include/embree3; Embree 4 on Debian 13 and Ubuntu \
                           24.04, headers in /usr/include/embree4), `embree-devel` on Fedora, `embree` on Arch \
                           or Homebrew";
const CLANG_HINT: &str = "install `libclang-dev` (bindgen needs libclang to read the Embree headers)";
const CHOICE_ENV: &str = "LIGHTDEPTH_EMBREE";

fn fail(msg: &str) -> ! {
    // A plain message and a non-zero exit: cargo prints it without a Rust backtrace.
    eprintln!("\nerror: lightdepth build: {msg}\n");
    exit(1);
}

/// Directories to search for `embree{3,4}/rtcore.h`: EMBREE_INCLUDE_DIR first, then the usual ones.
fn include_dirs() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Some(d) = std::env::var_os("EMBREE_INCLUDE_DIR") {
        dirs.push(PathBuf::from(d));
    }
    for d in ["/usr/include", "/usr/local/include", "/opt/homebrew/include"] {
        dirs.push(PathBuf::from(d));
    }
    dirs
}

/// The first directory that holds `embree{major}/rtcore.h`.
fn find_include(major: u32) -> Option<PathBuf> {
    include_dirs().into_iter().find(|d| d.join(format!("embree{major}/rtcore.h")).is_file())
}

/// The major version `LIGHTDEPTH_EMBREE` asks for, if set (anything but 3, 4 or blank fails).
fn requested_major() -> Option<u32> {
    let value = std::env::var_os(CHOICE_ENV)?;
    let text = value.to_string_lossy();
    match text.trim() {
        "" => None,
        "3" => Some(3),
        "4" => Some(4),
        other => {
            fail(&format!("{CHOICE_ENV}={other:?}: expected 3 or 4 (or unset, to use whichever Embree is installed)"))
        }
    }
}

/// Is a linkable `libembree{major}` in EMBREE_LIB_DIR or a usual library directory? Only used for
/// a clearer message: the linker may know directories this does not.
fn library_found(major: u32, lib_dir: Option<&Path>) -> bool {
    let mut dirs: Vec<PathBuf> = lib_dir.map(Path::to_path_buf).into_iter().collect();
    for d in [
        "/usr/lib",
        "/usr/lib64",
        "/usr/local/lib",
        "/opt/homebrew/lib",
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
    ] {
        dirs.push(PathBuf::from(d));
    }
    let names = [format!("libembree{major}.so"), format!("libembree{major}.dylib"), format!("embree{major}.lib")];
    dirs.iter().any(|d| names.iter().any(|n| d.join(n).exists()))
}

/// With the `denoise` feature and an Open Image Denoise named by OIDN_DIR (`make oidn` lays one
/// out in target/oidn): its `lib` folder goes on the run-time search path of every binary the
/// package links (the CLI, tests, benches), so that they find the library where it was built
/// against. A system OIDN found through pkg-config needs nothing.
fn oidn_rpath() {
    println!("cargo:rerun-if-env-changed=OIDN_DIR");
    let Some(dir) = std::env::var_os("OIDN_DIR").filter(|d| !d.is_empty()) else { return };
    if std::env::var_os("CARGO_FEATURE_DENOISE").is_some() {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", Path::new(&dir).join("lib").display());
    }
}

fn main() {
    oidn_rpath();
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=ffi/embree.h");
    println!("cargo:rerun-if-changed=ffi/shim.c");
    println!("cargo:rerun-if-env-changed=EMBREE_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=EMBREE_LIB_DIR");
    println!("cargo:rerun-if-env-changed=LIBCLANG_PATH");
    println!("cargo:rerun-if-env-changed={CHOICE_ENV}");
    println!("cargo::rustc-check-cfg=cfg(embree4)");

    let (major, include) = match requested_major() {
        Some(m) => match find_include(m) {
            Some(dir) => (m, dir),
            None => fail(&format!(
                "{CHOICE_ENV}={m} asks for Embree {m}, but its headers (embree{m}/rtcore.h) were not found; \
                 {HEADER_HINT}, or set EMBREE_INCLUDE_DIR to the directory that contains embree{m}/"
            )),
        },
        None => match find_include(4).map(|d| (4, d)).or_else(|| find_include(3).map(|d| (3, d))) {
            Some(found) => found,
            None => fail(&format!(
                "the Embree headers (embree4/rtcore.h or embree3/rtcore.h) were not found; {HEADER_HINT}, or set \
                 EMBREE_INCLUDE_DIR to the directory that contains embree4/ or embree3/"
            )),
        },
    };
    // The headers that are there: one that changes or goes away (a system upgrade from Embree 3
    // to 4) builds again. A header that is not there is not watched: cargo takes a missing file
    // as changed and would run this script, and rebuild the library, on every build. So an
    // Embree installed beside the one built against is picked up by `cargo clean` or by
    // LIGHTDEPTH_EMBREE.
    for d in include_dirs() {
        for m in [3, 4] {
            let header = d.join(format!("embree{m}/rtcore.h"));
            if header.exists() {
                println!("cargo:rerun-if-changed={}", header.display());
            }
        }
    }
    let define = format!("-DLD_EMBREE_MAJOR={major}");

    // bindgen panics (deep inside clang-sys) when libclang cannot be loaded: catch that and say
    // which package to install instead of printing a backtrace.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let generated = std::panic::catch_unwind(|| {
        bindgen::Builder::default()
            .header("ffi/embree.h")
            .clang_arg(format!("-I{}", include.display()))
            .clang_arg(&define)
            .allowlist_function("rtc.*")
            .allowlist_function("ld_rtc_.*")
            .allowlist_type("RTC.*")
            .allowlist_var("RTC_.*")
            .default_enum_style(bindgen::EnumVariation::Consts)
            .prepend_enum_name(false)
            .layout_tests(true)
            .derive_default(true)
            .generate_comments(false)
            .rust_edition(bindgen::RustEdition::Edition2024)
            .generate()
    });
    std::panic::set_hook(default_hook);
    let bindings = match generated {
        Ok(b) => b,
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("bindgen panicked");
            fail(&format!("bindgen could not run ({what}); {CLANG_HINT}"));
        }
    };
    let bindings = match bindings {
        Ok(b) => b,
        Err(e) => fail(&format!(
            "bindgen could not read ffi/embree.h for Embree {major} ({e}); {HEADER_HINT} and {CLANG_HINT}"
        )),
    };
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    if let Err(e) = bindings.write_to_file(out.join("embree_bindings.rs")) {
        fail(&format!("could not write the Embree bindings to {}: {e}", out.display()));
    }

    cc::Build::new()
        .file("ffi/shim.c")
        .include(&include)
        .include(Path::new("ffi"))
        .define("LD_EMBREE_MAJOR", major.to_string().as_str())
        .warnings(true)
        .compile("lightdepth_embree_shim");

    let lib_dir = std::env::var_os("EMBREE_LIB_DIR").map(PathBuf::from);
    if let Some(d) = &lib_dir {
        println!("cargo:rustc-link-search=native={}", d.display());
        // A library outside the loader's directories (the Embree 4 of `make test-embree4`): record
        // the directory in every binary so tests, benches and `cargo run` find it without
        // LD_LIBRARY_PATH. DT_RPATH rather than DT_RUNPATH on ELF targets: the loader applies it to
        // libembree's own dependencies (its TBB) too.
        let target_os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
        if target_os == "linux" {
            println!("cargo:rustc-link-arg=-Wl,--disable-new-dtags,-rpath,{}", d.display());
        } else if target_os == "macos" {
            println!("cargo:rustc-link-arg=-Wl,-rpath,{}", d.display());
        }
    }
    if !library_found(major, lib_dir.as_deref()) {
        println!(
            "cargo:warning=found the Embree {major} headers in {} but no libembree{major} library in the usual \
             directories; if linking fails, {HEADER_HINT}, or set EMBREE_LIB_DIR",
            include.display()
        );
    }
    if major == 4 {
        println!("cargo:rustc-cfg=embree4");
    }
    println!("cargo:rustc-env=LIGHTDEPTH_EMBREE_MAJOR={major}");
    println!("cargo:rustc-link-lib=dylib=embree{major}");
}
