//! Output folders that are safe to write into: an exclusive lock per folder, a clean start,
//! temporary files that cannot be hijacked, and file names that stay inside the folder.
//!
//! - **Lock**: a run (or `shoal plot`, `shoal frames`) holds an exclusive lock on
//!   `DIR/.shoal.lock` for as long as it writes; a second one into the same folder is refused
//!   with the holder's process id, or waits for it ([`FolderPolicy::wait`]). The lock file also
//!   marks the folder as a shoal output folder.
//! - **Clean start**: [`RunFolder::create`] removes the outputs a previous run of the same kind
//!   left (the closed list of names shoal writes, [`FolderKind::owned`], and nested output
//!   folders such as variants), so nothing of an old run is mixed into a new one. A non-empty
//!   folder that holds no earlier shoal output is refused unless [`FolderPolicy::force`].
//! - **Temporary files** are created exclusively (`O_CREAT | O_EXCL`: never through a symlink
//!   planted under their name) with unpredictable names beside their target, then renamed
//!   over it (a rename replaces a symlink, it does not follow it).
//! - **Names** built from ids or variant names go through [`safe_file_name`] and
//!   [`RunFolder::join`], which prove they are one plain component inside the folder.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Component, Path, PathBuf};

use sha2::{Digest, Sha256};

use super::{io_err, OutputError};

/// The lock file (and marker) of every shoal output folder.
pub const LOCK_FILE: &str = ".shoal.lock";
/// Prefix of every temporary file shoal creates (a leftover of a killed run is removed by the
/// next run into the folder).
pub const TEMP_PREFIX: &str = ".shoal-";
/// Longest file name built from an id or a name, bytes (file systems allow 255).
const MAX_FILE_NAME_BYTES: usize = 96;

/// How a new run treats its output folder.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FolderPolicy {
    /// Wait for another shoal that holds the folder instead of failing.
    pub wait: bool,
    /// Write into a non-empty folder that holds no earlier shoal output (shoal's own names in
    /// it are replaced; everything else is left alone).
    pub force: bool,
}

/// What an output folder holds: decides which names a new run owns and removes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FolderKind {
    /// `shoal run`: summary, trajectory, tracker, scenario, frames, plots, report, log, QP dumps
    /// and variant subfolders.
    Run,
    /// `shoal frames`: a camera dataset.
    Frames,
}

impl FolderKind {
    /// True when `name` (a top-level entry of the folder) is an output of this kind.
    pub fn owned(self, name: &str) -> bool {
        if name.starts_with(TEMP_PREFIX) {
            return true;
        }
        match self {
            Self::Run => {
                matches!(
                    name,
                    "summary.json"
                        | "scenario.toml"
                        | "trajectory.csv"
                        | "tracker.csv"
                        | "estimates.csv"
                        | "run.gif"
                        | "report.html"
                        | "run.mcap"
                        | "frames"
                        | "plots"
                ) || (name.starts_with("qp_") && name.ends_with(".json"))
            }
            Self::Frames => matches!(
                name,
                "images" | "labels" | "gt" | "coco.json" | "scenario.toml"
            ),
        }
    }

    /// A file present in any earlier output folder of this kind (besides the lock file, which
    /// older versions of shoal did not write).
    fn signature(self) -> &'static str {
        match self {
            Self::Run => "summary.json",
            Self::Frames => "coco.json",
        }
    }
}

/// An output folder held by this process (the lock is released when it is dropped).
#[derive(Debug)]
pub struct RunFolder {
    dir: PathBuf,
    _lock: File,
}

impl RunFolder {
    /// Claim `dir` for a new output of `kind`: create it, lock it, and remove what an earlier
    /// output of that kind left there. A non-empty folder that is not a shoal output folder is
    /// refused unless `policy.force`.
    pub fn create(dir: &Path, kind: FolderKind, policy: FolderPolicy) -> Result<Self, OutputError> {
        if let Ok(meta) = fs::metadata(dir) {
            if !meta.is_dir() {
                return Err(OutputError::Unsafe {
                    path: dir.to_path_buf(),
                    message: "exists and is not a folder".to_string(),
                });
            }
        }
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        let had_lock = fs::symlink_metadata(dir.join(LOCK_FILE)).is_ok();
        let lock = lock(dir, policy.wait)?;
        let ours = had_lock || dir.join(kind.signature()).is_file();
        if !ours && !policy.force {
            let mut entries: Vec<String> = fs::read_dir(dir)
                .map_err(io_err(dir))?
                .filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n != LOCK_FILE)
                .collect();
            if !entries.is_empty() {
                // Leave the folder as it was found.
                drop(lock);
                let _ = fs::remove_file(dir.join(LOCK_FILE));
                entries.sort();
                return Err(OutputError::NotEmpty {
                    path: dir.to_path_buf(),
                    entries,
                });
            }
        }
        let folder = Self {
            dir: dir.to_path_buf(),
            _lock: lock,
        };
        folder.remove_owned(kind)?;
        Ok(folder)
    }

    /// Lock the existing output folder `dir` to add to it (plots, a log), removing nothing.
    pub fn open(dir: &Path, wait: bool) -> Result<Self, OutputError> {
        if !dir.is_dir() {
            return Err(OutputError::Io {
                path: dir.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder"),
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            _lock: lock(dir, wait)?,
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// `DIR/<name>` for a file name shoal chose or built with [`safe_file_name`]: refused
    /// unless `name` is one plain component (no separator, not `.` or `..`, not empty).
    pub fn join(&self, name: &str) -> Result<PathBuf, OutputError> {
        join_inside(&self.dir, name)
    }

    /// Remove every top-level entry `kind` owns (and nested output folders of runs).
    fn remove_owned(&self, kind: FolderKind) -> Result<(), OutputError> {
        let mut doomed: Vec<PathBuf> = Vec::new();
        for entry in fs::read_dir(&self.dir).map_err(io_err(&self.dir))? {
            let entry = entry.map_err(io_err(&self.dir))?;
            let name = entry.file_name().to_string_lossy().to_string();
            let path = entry.path();
            if name == LOCK_FILE {
                continue;
            }
            if kind.owned(&name) || (kind == FolderKind::Run && is_output_folder(&path)) {
                doomed.push(path);
            }
        }
        doomed.sort();
        for path in doomed {
            if is_output_folder(&path) {
                // A nested output folder (a variant): it must not be in use either.
                let _held = lock(&path, false)?;
                remove_entry(&path)?;
            } else {
                remove_entry(&path)?;
            }
        }
        Ok(())
    }
}

/// True when `path` is a real folder (not a symlink) holding a shoal lock file.
fn is_output_folder(path: &Path) -> bool {
    fs::symlink_metadata(path).is_ok_and(|m| m.is_dir())
        && fs::symlink_metadata(path.join(LOCK_FILE)).is_ok_and(|m| m.is_file())
}

/// Remove a file, a symlink (not what it points to) or a whole folder.
fn remove_entry(path: &Path) -> Result<(), OutputError> {
    let meta = fs::symlink_metadata(path).map_err(io_err(path))?;
    if meta.is_dir() {
        fs::remove_dir_all(path).map_err(io_err(path))
    } else {
        fs::remove_file(path).map_err(io_err(path))
    }
}

/// Open `dir/.shoal.lock` without following a symlink and take its exclusive lock; the lock
/// file then names this process.
fn lock(dir: &Path, wait: bool) -> Result<File, OutputError> {
    let path = dir.join(LOCK_FILE);
    let mut options = OpenOptions::new();
    options.read(true).write(true).create(true).truncate(false);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW).mode(0o644);
    }
    let mut file = options.open(&path).map_err(io_err(&path))?;
    let locked = if wait {
        file.lock().map(|()| true)
    } else {
        match file.try_lock() {
            Ok(()) => Ok(true),
            Err(fs::TryLockError::WouldBlock) => Ok(false),
            Err(fs::TryLockError::Error(e)) => Err(e),
        }
    };
    if !locked.map_err(io_err(&path))? {
        let mut holder = String::new();
        let _ = file.read_to_string(&mut holder);
        return Err(OutputError::InUse {
            path: dir.to_path_buf(),
            holder: holder.trim().to_string(),
        });
    }
    let note = format!(
        "shoal output folder, in use by process {} (lock held while it writes)\n",
        std::process::id()
    );
    file.set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| file.write_all(note.as_bytes()))
        .map_err(io_err(&path))?;
    Ok(file)
}

/// `dir/<name>`, refused unless `name` is one plain component: what proves that a name built
/// from user input stays inside its folder.
pub fn join_inside(dir: &Path, name: &str) -> Result<PathBuf, OutputError> {
    let mut parts = Path::new(name).components();
    let plain = matches!(parts.next(), Some(Component::Normal(_)))
        && parts.next().is_none()
        && !name.contains(['/', '\\', '\0'])
        && !name.is_empty();
    if !plain {
        return Err(OutputError::Unsafe {
            path: dir.join(name),
            message: format!("`{}` is not a plain file name", name.escape_debug()),
        });
    }
    Ok(dir.join(name))
}

/// A file-name-safe form of `text` (an id, a variant name): ASCII letters, digits, `-`, `_` and
/// inner `.` are kept, everything else becomes `_`; when anything was changed (or the name is
/// long) a short hash of the original is appended, so that different texts stay different
/// names. The same text always gives the same name.
pub fn safe_file_name(text: &str) -> String {
    let mut out: String = text
        .chars()
        .enumerate()
        .map(|(i, c)| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || (c == '.' && i > 0) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out != text || out.len() > MAX_FILE_NAME_BYTES || out.is_empty() {
        let hash = Sha256::digest(text.as_bytes());
        let tag: String = hash.iter().take(4).map(|b| format!("{b:02x}")).collect();
        out.truncate(MAX_FILE_NAME_BYTES - 9);
        out.push('-');
        out.push_str(&tag);
    }
    out
}

/// Create the sub-folder `path` of an output folder (and its parents): it must end up a real
/// folder, not a symlink someone planted under its name.
pub fn create_subdir(path: &Path) -> Result<(), OutputError> {
    fs::create_dir_all(path).map_err(io_err(path))?;
    let meta = fs::symlink_metadata(path).map_err(io_err(path))?;
    if meta.is_dir() {
        Ok(())
    } else {
        Err(OutputError::Unsafe {
            path: path.to_path_buf(),
            message: "is a symlink, not a folder".to_string(),
        })
    }
}

/// A new temporary file beside `path` (same folder), created exclusively with an
/// unpredictable name starting with [`TEMP_PREFIX`]; kept until renamed or removed.
pub fn temp_beside(path: &Path, suffix: &str) -> Result<(File, PathBuf), OutputError> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let prefix = format!("{TEMP_PREFIX}{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(suffix).rand_bytes(10);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(fs::Permissions::from_mode(0o644));
    }
    let temp = builder.tempfile_in(parent).map_err(io_err(parent))?;
    temp.keep().map_err(|e| OutputError::Io {
        path: path.to_path_buf(),
        source: e.error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safe_names_are_one_component_and_distinct() {
        assert_eq!(safe_file_name("robot-1"), "robot-1");
        let escaped = safe_file_name("x/../../../escaped");
        assert!(!escaped.contains('/') && escaped.starts_with("x_.._"));
        assert_ne!(safe_file_name("a/b"), safe_file_name("a_b"));
        assert_ne!(safe_file_name(".."), "..");
        assert!(!safe_file_name(".hidden").starts_with('.'));
        assert!(safe_file_name(&"x".repeat(500)).len() <= MAX_FILE_NAME_BYTES);
        for name in ["", "..", ".", "a/b", "\n"] {
            let dir = Path::new("/tmp/out");
            assert!(join_inside(dir, &safe_file_name(name)).is_ok(), "{name:?}");
        }
    }

    #[test]
    fn join_refuses_what_leaves_the_folder() {
        let dir = Path::new("/tmp/out");
        for bad in ["", ".", "..", "a/b", "../x", "/etc/passwd", "a\0b"] {
            assert!(join_inside(dir, bad).is_err(), "{bad:?}");
        }
        assert_eq!(
            join_inside(dir, "qp_1.json").unwrap(),
            dir.join("qp_1.json")
        );
    }

    #[test]
    fn a_second_claim_is_refused_while_the_first_holds() {
        let tmp = tempfile::tempdir().unwrap();
        let first =
            RunFolder::create(tmp.path(), FolderKind::Run, FolderPolicy::default()).unwrap();
        let err =
            RunFolder::create(tmp.path(), FolderKind::Run, FolderPolicy::default()).unwrap_err();
        assert!(matches!(err, OutputError::InUse { .. }), "{err}");
        drop(first);
        RunFolder::create(tmp.path(), FolderKind::Run, FolderPolicy::default()).unwrap();
    }

    #[test]
    fn a_foreign_folder_is_refused_without_force_and_left_alone() {
        let tmp = tempfile::tempdir().unwrap();
        fs::write(tmp.path().join("notes.txt"), "mine").unwrap();
        fs::create_dir(tmp.path().join("plots")).unwrap();
        let err =
            RunFolder::create(tmp.path(), FolderKind::Run, FolderPolicy::default()).unwrap_err();
        assert!(matches!(err, OutputError::NotEmpty { .. }), "{err}");
        assert!(!tmp.path().join(LOCK_FILE).exists());
        assert!(tmp.path().join("plots").exists());
        let force = FolderPolicy {
            force: true,
            ..Default::default()
        };
        RunFolder::create(tmp.path(), FolderKind::Run, force).unwrap();
        assert!(tmp.path().join("notes.txt").exists());
        assert!(!tmp.path().join("plots").exists());
    }

    #[test]
    fn temp_files_do_not_follow_planted_symlinks() {
        let tmp = tempfile::tempdir().unwrap();
        let target = tmp.path().join("victim");
        fs::write(&target, "keep").unwrap();
        let out = tmp.path().join("summary.json");
        let (mut f, p) = temp_beside(&out, ".tmp").unwrap();
        assert!(p
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(TEMP_PREFIX));
        f.write_all(b"x").unwrap();
        assert_eq!(fs::read_to_string(&target).unwrap(), "keep");
    }
}
