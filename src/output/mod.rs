//! Output: the run folder. Whole files are written atomically (an exclusive temporary file
//! with an unpredictable name, then a rename); the CSV files stream into such a `.partial`
//! file, whole rows at a time, that is renamed when the run ends, however it ends (a write
//! error included: the file is cut back to its last whole row), so a stopped run still leaves
//! a readable trajectory and summary. [`folder`] locks and cleans the folders themselves.
//!
//! Every file has one Rust type that it is written from and read back through: the rows of
//! `trajectory.csv` ([`TrajectoryRow`]) and `tracker.csv` ([`TrackerRow`]) here, `summary.json`
//! in [`crate::summary`], the frame dataset's JSON in [`crate::frames`].

mod estimates;
pub mod folder;
mod tracker;
mod trajectory;

pub use folder::{
    join_inside, safe_file_name, FolderKind, FolderPolicy, RunFolder, LOCK_FILE, TEMP_PREFIX,
};

pub use estimates::{read_estimates, EstimateRow, ESTIMATES_HEADER};
pub use tracker::{read_tracker, TrackerRow, TrackerStatus, TRACKER_HEADER};
pub use trajectory::{read_trajectory, RowKind, TrajectoryRow, TRAJECTORY_HEADER};

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

/// An output failure (setup tier: the run cannot write its results).
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file or folder could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A summary could not be serialised.
    #[error("cannot serialise {what}: {message}")]
    Serialize {
        /// What was being serialised.
        what: String,
        /// Why.
        message: String,
    },
    /// Another process (another shoal) holds the output folder.
    #[error("{}: the folder is in use by another shoal ({holder}); wait for it, pass --wait, or choose another --out", path.display())]
    InUse {
        /// The folder.
        path: PathBuf,
        /// What its lock file says about the holder.
        holder: String,
    },
    /// The output folder holds files that no shoal run wrote.
    #[error("{}: the folder is not empty and holds no earlier shoal output ({}); choose an empty or new folder, or pass --force to write into it (shoal's own names in it are replaced)", path.display(), entries.join(", "))]
    NotEmpty {
        /// The folder.
        path: PathBuf,
        /// What is in it.
        entries: Vec<String>,
    },
    /// A path would leave its folder or go through a symlink.
    #[error("{}: {message}", path.display())]
    Unsafe {
        /// The path.
        path: PathBuf,
        /// Why it is refused.
        message: String,
    },
    /// A file could not be read back as its schema.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line (0: the whole file).
        line: usize,
        /// What is wrong.
        message: String,
    },
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Create `dir` and its parents; it must end up a real folder (not a planted symlink).
pub fn create_dir(dir: &Path) -> Result<(), OutputError> {
    folder::create_subdir(dir)
}

/// Write `bytes` to `path` atomically: an exclusive temporary file beside it, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let (mut f, tmp) = folder::temp_beside(path, ".tmp")?;
    let written = f
        .write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(io_err(&tmp));
    drop(f);
    if let Err(e) = written.and_then(|()| fs::rename(&tmp, path).map_err(io_err(path))) {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    Ok(())
}

/// [`write_json`], and when that fails (a full disk has no room for a temporary file),
/// overwrite the existing file at `path` in place: what the run's final `summary.json` does,
/// so that a full disk still leaves the status `failed` (the `running` summary written at the
/// start reserved the room, see [`write_json_reserved`]).
pub fn write_json_or_overwrite<T: serde::Serialize>(
    path: &Path,
    value: &T,
) -> Result<(), OutputError> {
    let text = json_text(path, value)?;
    match write_atomic(path, text.as_bytes()) {
        Ok(()) => Ok(()),
        Err(first) => overwrite_in_place(path, text.as_bytes()).map_err(|_| first),
    }
}

/// [`write_json`] followed by `reserve_bytes` of spaces (JSON allows trailing white space): room
/// that [`write_json_or_overwrite`] can overwrite in place when the disk is full.
pub fn write_json_reserved<T: serde::Serialize>(
    path: &Path,
    value: &T,
    reserve_bytes: usize,
) -> Result<(), OutputError> {
    let mut text = json_text(path, value)?;
    text.extend(std::iter::repeat_n(' ', reserve_bytes));
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Overwrite the regular file at `path` with `bytes` where it is (no new file, no symlink
/// followed), then cut it to their length.
fn overwrite_in_place(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let mut options = fs::OpenOptions::new();
    options.write(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW);
    }
    let mut f = options.open(path).map_err(io_err(path))?;
    f.write_all(bytes)
        .and_then(|()| f.set_len(bytes.len() as u64))
        .and_then(|()| f.sync_all())
        .map_err(io_err(path))
}

fn json_text<T: serde::Serialize>(path: &Path, value: &T) -> Result<String, OutputError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| OutputError::Serialize {
        what: path.display().to_string(),
        message: e.to_string(),
    })?;
    text.push('\n');
    Ok(text)
}

/// Serialise `value` as pretty JSON (with a final newline) and write it atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    let text = json_text(path, value)?;
    write_atomic(path, text.as_bytes())
}

/// One row of a CSV file, as it is written (one schema type per file).
pub trait CsvRow {
    /// The row's fields (fixed precision, so that equal runs give equal bytes).
    fn fields(&self) -> Vec<String>;
}

/// Bytes of whole rows a [`CsvStream`] collects before it writes them to its file.
const CSV_CHUNK_BYTES: usize = 64 * 1024;

/// Streams CSV rows into a temporary `.partial` file beside `path` (RFC 4180: a field with a
/// comma, a quote or a line break is quoted); [`CsvStream::finish`] renames it, so a file under
/// its final name is always whole. Rows reach the file whole: a write error (a full disk)
/// cuts the file back to the last whole row, and the stream refuses further rows.
pub struct CsvStream {
    rows: csv::Writer<Vec<u8>>,
    file: File,
    /// Bytes of whole rows in the file.
    durable: u64,
    failed: bool,
    partial: PathBuf,
    path: PathBuf,
}

impl CsvStream {
    /// Start `path` with its `header` line (comma-separated names).
    pub fn create(path: &Path, header: &str) -> Result<Self, OutputError> {
        let (file, partial) = folder::temp_beside(path, ".partial")?;
        let mut rows = csv::Writer::from_writer(Vec::new());
        rows.write_record(header.split(','))
            .map_err(|e| csv_err(&partial, e))?;
        let mut stream = Self {
            rows,
            file,
            durable: 0,
            failed: false,
            partial,
            path: path.to_path_buf(),
        };
        stream.write_rows()?;
        Ok(stream)
    }

    /// Append one row.
    pub fn row(&mut self, row: &impl CsvRow) -> Result<(), OutputError> {
        if self.failed {
            return Err(OutputError::Io {
                path: self.partial.clone(),
                source: std::io::Error::other("an earlier write failed"),
            });
        }
        self.rows
            .write_record(row.fields())
            .map_err(|e| csv_err(&self.partial, e))?;
        if self.rows.get_ref().len() >= CSV_CHUNK_BYTES {
            self.write_rows()?;
        }
        Ok(())
    }

    /// Write the collected rows to the file; on an error, cut it back to its whole rows.
    fn write_rows(&mut self) -> Result<(), OutputError> {
        let rows = std::mem::replace(&mut self.rows, csv::Writer::from_writer(Vec::new()));
        let bytes = rows.into_inner().map_err(|e| OutputError::Io {
            path: self.partial.clone(),
            source: std::io::Error::other(e.to_string()),
        })?;
        match self.file.write_all(&bytes) {
            Ok(()) => {
                self.durable += bytes.len() as u64;
                Ok(())
            }
            Err(e) => {
                self.failed = true;
                let _ = self.file.set_len(self.durable);
                Err(io_err(&self.path)(e))
            }
        }
    }

    /// Write what is left and move the file to its final name (after a write error too: the
    /// rows that were written whole are kept).
    pub fn finish(mut self) -> Result<PathBuf, OutputError> {
        let written = if self.failed {
            Ok(())
        } else {
            self.write_rows()
        };
        drop(self.file);
        fs::rename(&self.partial, &self.path).map_err(io_err(&self.path))?;
        written.map(|()| self.path)
    }
}

fn csv_err(path: &Path, e: csv::Error) -> OutputError {
    OutputError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    }
}

/// Read the rows of the CSV file at `path`, whose header must be `header`, parsing each with
/// `parse` (its fields by position); a bad row is an error naming its line.
pub fn read_csv<T>(
    path: &Path,
    header: &str,
    parse: impl Fn(&csv::StringRecord) -> Result<T, String>,
) -> Result<Vec<T>, OutputError> {
    let bad = |line: u64, message: String| OutputError::Parse {
        path: path.to_path_buf(),
        line: line as usize,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .from_path(path)
        .map_err(|e| bad(0, e.to_string()))?;
    let found: Vec<String> = reader
        .headers()
        .map_err(|e| bad(1, e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    if found.join(",") != header {
        return Err(bad(
            1,
            format!(
                "expected the header `{header}`, found `{}`",
                found.join(",")
            ),
        ));
    }
    let mut out = Vec::new();
    for record in reader.records() {
        let record =
            record.map_err(|e| bad(e.position().map_or(0, |p| p.line()), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line());
        out.push(parse(&record).map_err(|m| bad(line, m))?);
    }
    Ok(out)
}

/// A number as the CSV files print it: `decimals` places, `-0` printed as `0` so that the bytes
/// do not depend on the sign of zero.
pub fn fixed(v: f64, decimals: usize) -> String {
    let v = if v.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
        0.0
    } else {
        v
    };
    format!("{v:.decimals$}")
}

/// Push the three fields of an optional vector (empty fields when absent).
pub fn vec_fields(out: &mut Vec<String>, v: Option<Vector3<f64>>, decimals: usize) {
    match v {
        Some(v) => out.extend(v.iter().map(|c| fixed(*c, decimals))),
        None => out.extend(std::iter::repeat_n(String::new(), 3)),
    }
}

/// The number in field `k` (`name` for the message).
pub fn parse_f64(record: &csv::StringRecord, k: usize, name: &str) -> Result<f64, String> {
    let cell = record.get(k).unwrap_or("").trim();
    cell.parse::<f64>()
        .map_err(|_| format!("`{name}`: not a number: `{cell}`"))
}

/// The vector in fields `k..k + 3`, or none when all three are empty.
pub fn parse_vec(
    record: &csv::StringRecord,
    k: usize,
    name: &str,
) -> Result<Option<Vector3<f64>>, String> {
    if (k..k + 3).all(|i| record.get(i).is_none_or(|c| c.trim().is_empty())) {
        return Ok(None);
    }
    Ok(Some(Vector3::new(
        parse_f64(record, k, name)?,
        parse_f64(record, k + 1, name)?,
        parse_f64(record, k + 2, name)?,
    )))
}
