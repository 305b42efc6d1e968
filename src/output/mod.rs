//! Output: the run folder. Whole files are written atomically (temp + rename); the CSV files
//! stream into a `.partial` file that is renamed when the run ends, however it ends, so a
//! stopped run still leaves a readable trajectory and summary.
//!
//! Every file has one Rust type that it is written from and read back through: the rows of
//! `trajectory.csv` ([`TrajectoryRow`]) and `tracker.csv` ([`TrackerRow`]) here, `summary.json`
//! in [`crate::summary`], the frame dataset's JSON in [`crate::frames`].

mod tracker;
mod trajectory;

pub use tracker::{read_tracker, TrackerRow, TrackerStatus, TRACKER_HEADER};
pub use trajectory::{read_trajectory, RowKind, TrajectoryRow, JET_COUNT, TRAJECTORY_HEADER};

use std::fs::{self, File};
use std::io::{BufWriter, Write};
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

/// Create `dir` and its parents.
pub fn create_dir(dir: &Path) -> Result<(), OutputError> {
    fs::create_dir_all(dir).map_err(io_err(dir))
}

/// Write `bytes` to `path` atomically: a temporary file beside it, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let tmp = tmp_path(path, "tmp");
    {
        let mut f = File::create(&tmp).map_err(io_err(&tmp))?;
        f.write_all(bytes).map_err(io_err(&tmp))?;
        f.sync_all().map_err(io_err(&tmp))?;
    }
    fs::rename(&tmp, path).map_err(io_err(path))
}

/// Serialise `value` as pretty JSON (with a final newline) and write it atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| OutputError::Serialize {
        what: path.display().to_string(),
        message: e.to_string(),
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

fn tmp_path(path: &Path, ext: &str) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".");
    name.push(ext);
    path.with_file_name(name)
}

/// One row of a CSV file, as it is written (one schema type per file).
pub trait CsvRow {
    /// The row's fields (fixed precision, so that equal runs give equal bytes).
    fn fields(&self) -> Vec<String>;
}

/// Streams CSV rows into `<name>.partial` (RFC 4180: a field with a comma, a quote or a line
/// break is quoted); [`CsvStream::finish`] renames it, so a file under its final name is always
/// whole.
pub struct CsvStream {
    out: csv::Writer<BufWriter<File>>,
    partial: PathBuf,
    path: PathBuf,
}

impl CsvStream {
    /// Start `path` with its `header` line (comma-separated names).
    pub fn create(path: &Path, header: &str) -> Result<Self, OutputError> {
        let partial = tmp_path(path, "partial");
        let file = File::create(&partial).map_err(io_err(&partial))?;
        let mut out = csv::Writer::from_writer(BufWriter::new(file));
        out.write_record(header.split(','))
            .map_err(|e| csv_err(&partial, e))?;
        Ok(Self {
            out,
            partial,
            path: path.to_path_buf(),
        })
    }

    /// Append one row.
    pub fn row(&mut self, row: &impl CsvRow) -> Result<(), OutputError> {
        self.out
            .write_record(row.fields())
            .map_err(|e| csv_err(&self.partial, e))
    }

    /// Flush and move the file to its final name.
    pub fn finish(mut self) -> Result<PathBuf, OutputError> {
        self.out.flush().map_err(io_err(&self.partial))?;
        fs::rename(&self.partial, &self.path).map_err(io_err(&self.path))?;
        Ok(self.path)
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
