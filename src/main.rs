//! The `lightdepth` binary: the command line of [`lightdepth::cli`].

fn main() -> std::process::ExitCode {
    lightdepth::cli::main()
}
