//! Why a path the user named cannot be read as an input file: not there, a folder, a FIFO or a
//! device, a dangling symbolic link or a loop of them. The loaders name the reason rather than
//! calling every one of them "not found" (a FIFO would also block a reader forever).

use std::io::ErrorKind;
use std::os::unix::fs::FileTypeExt;
use std::path::Path;

/// `None` when `path` is a regular file (through any symbolic links), else what it is instead,
/// as the end of a sentence that starts with the file's name: "not found", "is a folder, not a
/// file", ….
pub fn not_a_file(path: &Path) -> Option<String> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => None,
        Ok(m) => {
            let t = m.file_type();
            let what = if t.is_dir() {
                "a folder"
            } else if t.is_fifo() {
                "a FIFO (named pipe)"
            } else if t.is_char_device() {
                "a character device"
            } else if t.is_block_device() {
                "a block device"
            } else if t.is_socket() {
                "a socket"
            } else {
                "not a regular file"
            };
            Some(format!("is {what}, not a file"))
        }
        Err(e) if e.kind() == ErrorKind::NotFound => Some(match std::fs::symlink_metadata(path) {
            Ok(_) => "is a symbolic link to a file that does not exist".into(),
            Err(_) => "not found".into(),
        }),
        // ELOOP: a loop of symbolic links.
        Err(e) if e.raw_os_error() == Some(40) => Some("is a loop of symbolic links".into()),
        Err(e) if e.kind() == ErrorKind::PermissionDenied => Some("cannot be read: permission denied".into()),
        Err(e) => Some(format!("cannot be read: {}", plain_io_error(&e))),
    }
}

/// An I/O error as plain words, without Rust's `(os error N)` suffix.
pub fn plain_io_error(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.rfind(" (os error ") {
        Some(i) => s[..i].to_string(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_of_non_file_is_named() {
        let dir = std::env::temp_dir().join(format!("ld-file-check-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("a.obj");
        std::fs::write(&file, "v 0 0 0\n").unwrap();
        assert_eq!(not_a_file(&file), None);
        assert_eq!(not_a_file(&dir.join("none.obj")).as_deref(), Some("not found"));
        assert_eq!(not_a_file(&dir).as_deref(), Some("is a folder, not a file"));
        assert_eq!(not_a_file(Path::new("/dev/zero")).as_deref(), Some("is a character device, not a file"));
        let fifo = dir.join("fifo.obj");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        assert_eq!(not_a_file(&fifo).as_deref(), Some("is a FIFO (named pipe), not a file"));
        std::os::unix::fs::symlink(dir.join("lb.obj"), dir.join("la.obj")).unwrap();
        std::os::unix::fs::symlink(dir.join("la.obj"), dir.join("lb.obj")).unwrap();
        assert_eq!(not_a_file(&dir.join("la.obj")).as_deref(), Some("is a loop of symbolic links"));
        std::os::unix::fs::symlink(dir.join("gone.obj"), dir.join("dangling.obj")).unwrap();
        assert_eq!(
            not_a_file(&dir.join("dangling.obj")).as_deref(),
            Some("is a symbolic link to a file that does not exist")
        );
        std::os::unix::fs::symlink(&file, dir.join("ok.obj")).unwrap();
        assert_eq!(not_a_file(&dir.join("ok.obj")), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
