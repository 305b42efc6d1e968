//! `trajectory.csv`: one row per body per control step ([`TrajectoryRow`]).

use std::path::Path;

use nalgebra::Vector3;

use super::{fixed, parse_f64, parse_vec, read_csv, vec_fields, CsvRow, OutputError};

/// The header of `trajectory.csv`.
pub const TRAJECTORY_HEADER: &str = "t_s,id,kind,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,yaw_rad,\
ref_x_m,ref_y_m,ref_z_m,fx_n,fy_n,fz_n,current_x_mps,current_y_mps,current_z_mps,\
jet0_n,jet1_n,jet2_n,jet3_n";

/// Jets of an `x_jets` drive, as `trajectory.csv` lists them.
pub const JET_COUNT: usize = 4;

/// What kind of body a row is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// A robot.
    Robot,
    /// An obstacle.
    Obstacle,
}

impl RowKind {
    /// `robot` or `obstacle`, as written.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Robot => "robot",
            Self::Obstacle => "obstacle",
        }
    }

    /// The kind written as `text`.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "robot" => Ok(Self::Robot),
            "obstacle" => Ok(Self::Obstacle),
            other => Err(format!(
                "`kind`: expected robot or obstacle, found `{other}`"
            )),
        }
    }
}

/// One row of `trajectory.csv`: a body's state at a control step.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryRow {
    /// Simulated time, s.
    pub t_s: f64,
    /// Body id.
    pub id: String,
    /// Robot or obstacle.
    pub kind: RowKind,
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
    /// The four jets' thrusts (robots with `x_jets` actuation; jet k at body angle
    /// 45° + 90° k), after their lag, at `t_s`, N.
    pub jet_thrusts_n: Option<[f64; JET_COUNT]>,
}

impl CsvRow for TrajectoryRow {
    fn fields(&self) -> Vec<String> {
        let mut out = Vec::with_capacity(23);
        out.push(format!("{:.4}", self.t_s));
        out.push(self.id.clone());
        out.push(self.kind.as_str().to_string());
        vec_fields(&mut out, Some(self.position_m), 6);
        vec_fields(&mut out, Some(self.velocity_mps), 6);
        out.push(format!("{:.6}", self.yaw_rad));
        vec_fields(&mut out, self.reference_m, 6);
        vec_fields(&mut out, self.command_n, 6);
        vec_fields(&mut out, Some(self.current_mps), 6);
        match self.jet_thrusts_n {
            Some(jets) => out.extend(jets.iter().map(|j| fixed(*j, 6))),
            None => out.extend(std::iter::repeat_n(String::new(), JET_COUNT)),
        }
        out
    }
}

impl TrajectoryRow {
    /// The row in `record` (fields in [`TRAJECTORY_HEADER`] order).
    pub fn parse(record: &csv::StringRecord) -> Result<Self, String> {
        let required = |v: Option<Vector3<f64>>, what: &str| v.ok_or(format!("no {what}"));
        let t_s = parse_f64(record, 0, "t_s")?;
        if !(t_s.is_finite() && t_s >= 0.0) {
            return Err(format!("bad time {t_s}"));
        }
        Ok(Self {
            t_s,
            id: record.get(1).unwrap_or("").to_string(),
            kind: RowKind::parse(record.get(2).unwrap_or(""))?,
            position_m: required(parse_vec(record, 3, "position")?, "position")?,
            velocity_mps: required(parse_vec(record, 6, "velocity")?, "velocity")?,
            yaw_rad: parse_f64(record, 9, "yaw_rad")?,
            reference_m: parse_vec(record, 10, "reference")?,
            command_n: parse_vec(record, 13, "force")?,
            current_mps: required(parse_vec(record, 16, "current")?, "current")?,
            jet_thrusts_n: parse_jets(record, 19)?,
        })
    }

    /// `t_s` as whole nanoseconds (from the printed value).
    pub fn t_ns(&self) -> u64 {
        (self.t_s * 1e9).round() as u64
    }
}

/// The jets' thrusts in fields `k..k + 4`, or none when all are empty.
fn parse_jets(record: &csv::StringRecord, k: usize) -> Result<Option<[f64; JET_COUNT]>, String> {
    if (k..k + JET_COUNT).all(|i| record.get(i).is_none_or(|c| c.trim().is_empty())) {
        return Ok(None);
    }
    let mut jets = [0.0; JET_COUNT];
    for (n, jet) in jets.iter_mut().enumerate() {
        *jet = parse_f64(record, k + n, "jet thrust")?;
    }
    Ok(Some(jets))
}

/// Read a `trajectory.csv`.
pub fn read_trajectory(path: &Path) -> Result<Vec<TrajectoryRow>, OutputError> {
    read_csv(path, TRAJECTORY_HEADER, TrajectoryRow::parse)
}

#[cfg(test)]
mod tests {
    use super::super::CsvStream;
    use super::*;

    #[test]
    fn rows_are_fixed_precision_read_back_and_renamed_on_finish() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trajectory.csv");
        let mut w = CsvStream::create(&path, TRAJECTORY_HEADER).unwrap();
        let row = TrajectoryRow {
            t_s: 0.1,
            id: "robot,1".to_string(),
            kind: RowKind::Robot,
            position_m: Vector3::new(1.0, -0.0000001, 2.5),
            velocity_mps: Vector3::zeros(),
            yaw_rad: 0.0,
            reference_m: None,
            command_n: Some(Vector3::new(0.5, 0.0, 0.0)),
            current_mps: Vector3::zeros(),
            jet_thrusts_n: Some([1.7, 1.9, 1.5, 1.7]),
        };
        w.row(&row).unwrap();
        assert!(!path.exists());
        w.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let line = text.lines().nth(1).unwrap();
        assert!(line.starts_with("0.1000,\"robot,1\",robot,1.000000,0.000000,2.500000"));
        let back = read_trajectory(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].id, "robot,1");
        assert_eq!(back[0].position_m.y.to_bits(), 0.0f64.to_bits());
        assert_eq!(back[0].reference_m, None);
        assert_eq!(back[0].command_n, Some(Vector3::new(0.5, 0.0, 0.0)));
        assert_eq!(back[0].jet_thrusts_n, Some([1.7, 1.9, 1.5, 1.7]));
    }
}
