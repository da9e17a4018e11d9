//! Generates the Embree 3 bindings (bindgen over `ffi/embree.h`) and compiles `ffi/shim.c`.
//!
//! Missing prerequisites end the build with a message that names the Debian packages to
//! install instead of a backtrace.

use std::path::{Path, PathBuf};
use std::process::exit;

const HEADER_HINT: &str = "install Debian 12's `libembree-dev` (Embree 3.13, headers in /usr/include/embree3)";
const CLANG_HINT: &str = "install `libclang-dev` (bindgen needs libclang to read the Embree headers)";

fn fail(msg: &str) -> ! {
    // A plain message and a non-zero exit: cargo prints it without a Rust backtrace.
    eprintln!("\nerror: lightdepth build: {msg}\n");
    exit(1);
}

/// Directories to search for `embree3/rtcore.h`: EMBREE_INCLUDE_DIR first, then the usual ones.
fn find_embree_include() -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Some(d) = std::env::var_os("EMBREE_INCLUDE_DIR") {
        dirs.push(PathBuf::from(d));
    }
    dirs.push(PathBuf::from("/usr/include"));
    dirs.push(PathBuf::from("/usr/local/include"));
    dirs.into_iter().find(|d| d.join("embree3/rtcore.h").is_file())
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

    let Some(include) = find_embree_include() else {
        fail(&format!(
            "the Embree 3 headers (embree3/rtcore.h) were not found; {HEADER_HINT}, or set \
             EMBREE_INCLUDE_DIR to the directory that contains embree3/"
        ));
    };

    // bindgen panics (deep inside clang-sys) when libclang cannot be loaded: catch that and say
    // which package to install instead of printing a backtrace.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let generated = std::panic::catch_unwind(|| {
        bindgen::Builder::default()
            .header("ffi/embree.h")
            .clang_arg(format!("-I{}", include.display()))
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
        Err(e) => fail(&format!("bindgen could not read ffi/embree.h ({e}); {HEADER_HINT} and {CLANG_HINT}")),
    };
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    if let Err(e) = bindings.write_to_file(out.join("embree_bindings.rs")) {
        fail(&format!("could not write the Embree bindings to {}: {e}", out.display()));
    }

    cc::Build::new()
        .file("ffi/shim.c")
        .include(&include)
        .include(Path::new("ffi"))
        .warnings(true)
        .compile("lightdepth_embree_shim");

    if let Some(d) = std::env::var_os("EMBREE_LIB_DIR") {
        println!("cargo:rustc-link-search=native={}", PathBuf::from(d).display());
    }
    println!("cargo:rustc-link-lib=dylib=embree3");
}
