//! Output: the run folder. Whole files are written atomically (temp + rename); the trajectory
//! streams into a `.partial` file that is renamed when the run ends, however it ends, so a
//! stopped run still leaves a readable trajectory and summary.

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
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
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

/// One row of `trajectory.csv`.
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryRow<'a> {
    /// Simulated time, s.
    pub t_s: f64,
    /// Body id.
    pub id: &'a str,
    /// `robot` or `obstacle`.
    pub kind: &'a str,
    /// Position, m.
    pub position_m: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Reference position (robots), m.
    pub reference_m: Option<Vector3<f64>>,
    /// Commanded force (robots), N.
    pub command_n: Option<Vector3<f64>>,
    /// Water velocity at the body, m/s.
    pub current_mps: Vector3<f64>,
}

/// The header of `trajectory.csv`.
pub const TRAJECTORY_HEADER: &str = "t_s,id,kind,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,yaw_rad,\
ref_x_m,ref_y_m,ref_z_m,fx_n,fy_n,fz_n,current_x_mps,current_y_mps,current_z_mps";

/// Streams a CSV file into `<name>.partial`; [`CsvStream::finish`] renames it, so a file under
/// its final name is always whole.
pub struct CsvStream {
    out: BufWriter<File>,
    partial: PathBuf,
    path: PathBuf,
    rows: u64,
}

impl CsvStream {
    /// Start `path` with its `header` line.
    pub fn create(path: &Path, header: &str) -> Result<Self, OutputError> {
        let partial = tmp_path(path, "partial");
        let file = File::create(&partial).map_err(io_err(&partial))?;
        let mut out = BufWriter::new(file);
        writeln!(out, "{header}").map_err(io_err(&partial))?;
        Ok(Self {
            out,
            partial,
            path: path.to_path_buf(),
            rows: 0,
        })
    }

    /// Append one line (without its newline).
    pub fn line(&mut self, line: &str) -> Result<(), OutputError> {
        writeln!(self.out, "{line}").map_err(io_err(&self.partial))?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flush the rows so far to disk without ending the file.
    pub fn flush(&mut self) -> Result<(), OutputError> {
        self.out.flush().map_err(io_err(&self.partial))
    }

    /// Flush and move the file to its final name.
    pub fn finish(mut self) -> Result<PathBuf, OutputError> {
        self.out.flush().map_err(io_err(&self.partial))?;
        fs::rename(&self.partial, &self.path).map_err(io_err(&self.path))?;
        Ok(self.path)
    }
}

/// Streams `trajectory.csv` (see [`CsvStream`]).
pub struct TrajectoryWriter {
    csv: CsvStream,
}

impl TrajectoryWriter {
    /// Start `path` (the header is written at once).
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        Ok(Self {
            csv: CsvStream::create(path, TRAJECTORY_HEADER)?,
        })
    }

    /// Append one row (fixed-precision numbers, so equal runs give equal bytes).
    pub fn row(&mut self, r: &TrajectoryRow<'_>) -> Result<(), OutputError> {
        let mut line = String::with_capacity(200);
        use std::fmt::Write as _;
        let _ = write!(line, "{:.4},{},{}", r.t_s, r.id, r.kind);
        push_vec(&mut line, Some(r.position_m), 6);
        push_vec(&mut line, Some(r.velocity_mps), 6);
        let _ = write!(line, ",{:.6}", r.yaw_rad);
        push_vec(&mut line, r.reference_m, 6);
        push_vec(&mut line, r.command_n, 6);
        push_vec(&mut line, Some(r.current_mps), 6);
        self.csv.line(&line)
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.csv.rows()
    }

    /// Flush the rows so far to disk without ending the file.
    pub fn flush(&mut self) -> Result<(), OutputError> {
        self.csv.flush()
    }

    /// Flush and move the file to its final name.
    pub fn finish(self) -> Result<PathBuf, OutputError> {
        self.csv.finish()
    }
}

/// Header of `tracker.csv` (camera runs): one row per body per camera frame.
pub const TRACKER_HEADER: &str =
    "t_s,id,kind,status,fix_x_m,fix_y_m,fix_z_m,pixel_u,pixel_v,true_x_m,true_y_m,true_z_m,error_m";

/// One row of `tracker.csv`: what the vision tracker made of one body in one frame.
#[derive(Debug, Clone, Copy)]
pub struct TrackerRow<'a> {
    /// Time of the frame, s.
    pub t_s: f64,
    /// Body id.
    pub id: &'a str,
    /// `robot` or `obstacle`.
    pub kind: &'a str,
    /// `accepted`, `restarted`, `missed`, `rejected-<reason>` or `outlier`.
    pub status: &'a str,
    /// The tracker's fix (world, m), if any.
    pub fix_m: Option<Vector3<f64>>,
    /// The detection's pixel, if it saw anything.
    pub pixel_px: Option<[f64; 2]>,
    /// The body's true position, m.
    pub true_m: Vector3<f64>,
}

/// The CSV line of `r` (fixed precision; empty fields for what is absent).
pub fn tracker_line(r: &TrackerRow<'_>) -> String {
    use std::fmt::Write as _;
    let mut line = String::with_capacity(160);
    let _ = write!(line, "{:.4},{},{},{}", r.t_s, r.id, r.kind, r.status);
    push_vec(&mut line, r.fix_m, 6);
    match r.pixel_px {
        Some([u, v]) => {
            let _ = write!(line, ",{u:.3},{v:.3}");
        }
        None => line.push_str(",,"),
    }
    push_vec(&mut line, Some(r.true_m), 6);
    match r.fix_m {
        Some(f) => {
            let _ = write!(line, ",{:.6}", (f - r.true_m).xy().norm());
        }
        None => line.push(','),
    }
    line
}

fn push_vec(line: &mut String, v: Option<Vector3<f64>>, decimals: usize) {
    use std::fmt::Write as _;
    match v {
        Some(v) => {
            for c in v.iter() {
                // Print -0.000000 as 0.000000 so the bytes do not depend on the sign of zero.
                let c = if c.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
                    0.0
                } else {
                    *c
                };
                let _ = write!(line, ",{c:.decimals$}");
            }
        }
        None => line.push_str(",,,"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectory_rows_are_fixed_precision_and_renamed_on_finish() {
        let dir = std::env::temp_dir().join(format!("shoal-out-{}", std::process::id()));
        create_dir(&dir).unwrap();
        let path = dir.join("trajectory.csv");
        let mut w = TrajectoryWriter::create(&path).unwrap();
        w.row(&TrajectoryRow {
            t_s: 0.1,
            id: "robot-1",
            kind: "robot",
            position_m: Vector3::new(1.0, -0.0000001, 2.5),
            velocity_mps: Vector3::zeros(),
            yaw_rad: 0.0,
            reference_m: None,
            command_n: Some(Vector3::new(0.5, 0.0, 0.0)),
            current_mps: Vector3::zeros(),
        })
        .unwrap();
        assert!(!path.exists());
        w.finish().unwrap();
        let text = fs::read_to_string(&path).unwrap();
        let row = text.lines().nth(1).unwrap();
        assert!(row.starts_with("0.1000,robot-1,robot,1.000000,0.000000,2.500000"));
        assert_eq!(row.split(',').count(), TRAJECTORY_HEADER.split(',').count());
        fs::remove_dir_all(&dir).unwrap();
    }
}
