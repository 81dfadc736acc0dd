//! The workbench's files: one folder with `data/` (records and signals) and `models/`.
//! The client names files, never paths: a name is checked here before it reaches the file
//! system, so nothing outside the workspace can be read or written.

use super::ApiError;
use std::path::{Path, PathBuf};

/// Where a file lives in the workspace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Area {
    Data,
    Models,
    /// Study reports, a folder each.
    Reports,
}

impl Area {
    fn dir(self) -> &'static str {
        match self {
            Area::Data => "data",
            Area::Models => "models",
            Area::Reports => "reports",
        }
    }

    /// The file endings kept in this area; none for folders.
    fn endings(self) -> &'static [&'static str] {
        match self {
            Area::Data => &[".csv", ".txt", ".xlsx", ".mat"],
            Area::Models => &[".json"],
            Area::Reports => &[],
        }
    }
}

#[derive(Debug, Clone)]
pub struct Workspace {
    root: PathBuf,
}

/// The longest file name accepted.
const MAX_NAME: usize = 128;

impl Workspace {
    /// The workspace at `root`, its folders created.
    pub fn open(root: &Path) -> std::io::Result<Workspace> {
        for area in [Area::Data, Area::Models, Area::Reports] {
            std::fs::create_dir_all(root.join(area.dir()))?;
        }
        Ok(Workspace {
            root: root.canonicalize()?,
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The path of file `name` in `area`, if `name` is a plain file name: letters, digits,
    /// `.`, `-` and `_`, not starting with a dot, ending as the area's files do.
    pub fn path(&self, area: Area, name: &str) -> Result<PathBuf, ApiError> {
        let plain = !name.is_empty()
            && name.len() <= MAX_NAME
            && !name.starts_with('.')
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'));
        if !plain {
            return Err(ApiError::bad(format!(
                "`{name}` is not a file name: use letters, digits, `.`, `-` and `_` (at most {MAX_NAME}), not starting with a dot"
            )));
        }
        let endings = area.endings();
        if !endings.is_empty() && !endings.iter().any(|e| name.ends_with(e)) {
            return Err(ApiError::bad(format!(
                "`{name}`: {} files end in {}",
                area.dir(),
                area.endings().join(", ")
            )));
        }
        Ok(self.root.join(area.dir()).join(name))
    }

    /// The path of an existing file `name` in `area` (a folder's for the reports).
    pub fn existing(&self, area: Area, name: &str) -> Result<PathBuf, ApiError> {
        let path = self.path(area, name)?;
        if path.is_file() || (area == Area::Reports && path.is_dir()) {
            Ok(path)
        } else {
            Err(ApiError::not_found(format!(
                "no {} file `{name}`",
                area.dir()
            )))
        }
    }

    /// The files of `area`: name, size in bytes and modification time (s since the epoch),
    /// by name.
    pub fn list(&self, area: Area) -> Result<Vec<(String, u64, u64)>, ApiError> {
        let dir = self.root.join(area.dir());
        let mut files = Vec::new();
        for entry in std::fs::read_dir(&dir).map_err(ApiError::internal)? {
            let entry = entry.map_err(ApiError::internal)?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let Ok(meta) = entry.metadata() else { continue };
            // Temporary files of an atomic write in progress, and anything not ours, hidden.
            let kind_ok = if area == Area::Reports {
                meta.is_dir()
            } else {
                meta.is_file()
            };
            if !kind_ok || self.path(area, &name).is_err() {
                continue;
            }
            let modified = meta
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_secs());
            files.push((name, meta.len(), modified));
        }
        files.sort();
        Ok(files)
    }
}
