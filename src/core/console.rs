//! Messages to the user that never abort the program: progress, summaries and errors on stderr,
//! the comparison's metrics on stdout. `eprintln!` and `println!` panic when their stream is
//! gone (a log reader that exited, `lightdepth render … 2>&1 | head`), which would lose a render
//! at its next progress line; these macros drop the message instead.

/// `eprintln!` that ignores a failed write.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// `println!` that ignores a failed write.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}
