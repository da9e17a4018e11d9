//! Why a mesh file cannot be used, and where: the error the mesh loaders ([`super::mesh`]) and
//! their line finders (`obj_lines`, `ply_lines`) share.

use std::path::Path;

/// Why a mesh file cannot be used, and the line of the file where (OBJ, ASCII PLY), if known.
#[derive(Clone, Debug, PartialEq)]
pub struct FileError {
    /// 1-based.
    pub line: Option<usize>,
    pub message: String,
}

impl From<String> for FileError {
    fn from(message: String) -> FileError {
        FileError { line: None, message }
    }
}

impl FileError {
    /// The message after the file's name, `path:line: message` or `path: message`.
    pub fn at(&self, path: &Path) -> String {
        match self.line {
            Some(l) => format!("{}:{l}: {}", path.display(), self.message),
            None => format!("{}: {}", path.display(), self.message),
        }
    }
}
