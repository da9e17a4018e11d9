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

/// What the process is working on, for its progress lines: `frame 12` while a shot renders
/// that frame, so that every line a farm's log parser reads names its frame.
static CONTEXT: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());

/// Set (or with `None` clear) the context progress lines start with.
pub fn set_context(context: Option<String>) {
    if let Ok(mut c) = CONTEXT.lock() {
        *c = context.map_or(String::new(), |s| format!("{s}: "));
    }
}

/// The context with its `": "`, or nothing.
pub fn context() -> String {
    CONTEXT.lock().map(|c| c.clone()).unwrap_or_default()
}
