//! `estimates.csv` (`noisy` and `camera` runs): what the controllers acted on, one row per body
//! per control step ([`EstimateRow`]), beside the truth at the same instant, so that a sensing
//! error can be told from a control error.
//!
//! Every controller sees the same estimates (one UAV, one set of filters): robot `i`'s view of
//! robot `j` is row `j`. In `camera` mode the rows carry the diagonal of the Appendix A filter's
//! covariance (state [x, y, v, θ]) and, for robots, the depth filter's variance.

use std::path::Path;

use nalgebra::Vector3;

use super::{fixed, parse_f64, parse_vec, read_csv, vec_fields, CsvRow, OutputError, RowKind};
use crate::sensing::EstimateVariance;

/// Header of `estimates.csv`.
pub const ESTIMATES_HEADER: &str = "t_s,id,kind,est_x_m,est_y_m,est_z_m,est_vx_mps,est_vy_mps,\
est_vz_mps,est_yaw_rad,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,yaw_rad,var_x_m2,var_y_m2,\
var_speed_m2ps2,var_course_rad2,var_z_m2";

/// One row of `estimates.csv`: a body's estimate at a control step and its truth.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateRow {
    /// Control time, s.
    pub t_s: f64,
    /// Body id.
    pub id: String,
    /// Robot or obstacle.
    pub kind: RowKind,
    /// Estimated position, m.
    pub est_position_m: Vector3<f64>,
    /// Estimated velocity, m/s.
    pub est_velocity_mps: Vector3<f64>,
    /// Estimated yaw (robots), rad.
    pub est_yaw_rad: Option<f64>,
    /// True position, m.
    pub position_m: Vector3<f64>,
    /// True velocity, m/s.
    pub velocity_mps: Vector3<f64>,
    /// True yaw, rad.
    pub yaw_rad: f64,
    /// The filter's variances (`camera` mode).
    pub variance: Option<EstimateVariance>,
}

impl EstimateRow {
    /// Plan (x, y) distance of the estimate from the truth, m.
    pub fn plan_error_m(&self) -> f64 {
        (self.est_position_m.xy() - self.position_m.xy()).norm()
    }

    /// Distance of the estimated velocity from the true one, m/s.
    pub fn velocity_error_mps(&self) -> f64 {
        (self.est_velocity_mps - self.velocity_mps).norm()
    }

    /// The filter's 1-σ plan position uncertainty √(σx² + σy²), m.
    pub fn plan_sigma_m(&self) -> Option<f64> {
        self.variance.map(|v| (v.x_m2 + v.y_m2).max(0.0).sqrt())
    }

    /// `t_s` as whole nanoseconds (from the printed value).
    pub fn t_ns(&self) -> u64 {
        (self.t_s * 1e9).round() as u64
    }

    /// The row in `record` (fields in [`ESTIMATES_HEADER`] order).
    pub fn parse(record: &csv::StringRecord) -> Result<Self, String> {
        let required = |v: Option<Vector3<f64>>, what: &str| v.ok_or(format!("no {what}"));
        let optional = |k: usize, name: &str| -> Result<Option<f64>, String> {
            match record.get(k).map(str::trim) {
                None | Some("") => Ok(None),
                Some(_) => parse_f64(record, k, name).map(Some),
            }
        };
        let t_s = parse_f64(record, 0, "t_s")?;
        if !(t_s.is_finite() && t_s >= 0.0) {
            return Err(format!("bad time {t_s}"));
        }
        let var = [
            optional(17, "var_x_m2")?,
            optional(18, "var_y_m2")?,
            optional(19, "var_speed_m2ps2")?,
            optional(20, "var_course_rad2")?,
        ];
        let variance = match var {
            [Some(x_m2), Some(y_m2), Some(speed_m2ps2), Some(course_rad2)] => {
                Some(EstimateVariance {
                    x_m2,
                    y_m2,
                    speed_m2ps2,
                    course_rad2,
                    z_m2: optional(21, "var_z_m2")?,
                })
            }
            [None, None, None, None] => None,
            _ => return Err("some of the variances are empty".to_string()),
        };
        Ok(Self {
            t_s,
            id: record.get(1).unwrap_or("").to_string(),
            kind: RowKind::parse(record.get(2).unwrap_or(""))?,
            est_position_m: required(parse_vec(record, 3, "est position")?, "est position")?,
            est_velocity_mps: required(parse_vec(record, 6, "est velocity")?, "est velocity")?,
            est_yaw_rad: optional(9, "est_yaw_rad")?,
            position_m: required(parse_vec(record, 10, "position")?, "position")?,
            velocity_mps: required(parse_vec(record, 13, "velocity")?, "velocity")?,
            yaw_rad: parse_f64(record, 16, "yaw_rad")?,
            variance,
        })
    }
}

impl CsvRow for EstimateRow {
    fn fields(&self) -> Vec<String> {
        let mut out = Vec::with_capacity(22);
        out.push(format!("{:.4}", self.t_s));
        out.push(self.id.clone());
        out.push(self.kind.as_str().to_string());
        vec_fields(&mut out, Some(self.est_position_m), 6);
        vec_fields(&mut out, Some(self.est_velocity_mps), 6);
        out.push(self.est_yaw_rad.map_or(String::new(), |y| fixed(y, 6)));
        vec_fields(&mut out, Some(self.position_m), 6);
        vec_fields(&mut out, Some(self.velocity_mps), 6);
        out.push(fixed(self.yaw_rad, 6));
        // Variances span 1e-8 (a well-fixed position) to 10 (an unknown course): significant
        // digits, not fixed places.
        let sci = |v: f64| format!("{v:.6e}");
        match self.variance {
            Some(v) => {
                out.extend([v.x_m2, v.y_m2, v.speed_m2ps2, v.course_rad2].map(sci));
                out.push(v.z_m2.map_or(String::new(), sci));
            }
            None => out.extend(std::iter::repeat_n(String::new(), 5)),
        }
        out
    }
}

/// Read an `estimates.csv`.
pub fn read_estimates(path: &Path) -> Result<Vec<EstimateRow>, OutputError> {
    read_csv(path, ESTIMATES_HEADER, EstimateRow::parse)
}

#[cfg(test)]
mod tests {
    use super::super::CsvStream;
    use super::*;

    #[test]
    fn estimate_rows_round_trip_with_and_without_variances() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("estimates.csv");
        let mut w = CsvStream::create(&path, ESTIMATES_HEADER).unwrap();
        let robot = EstimateRow {
            t_s: 0.2,
            id: "robot-1".to_string(),
            kind: RowKind::Robot,
            est_position_m: Vector3::new(1.01, 2.0, -0.4),
            est_velocity_mps: Vector3::new(0.1, 0.0, 0.0),
            est_yaw_rad: Some(0.5),
            position_m: Vector3::new(1.0, 2.0, -0.4),
            velocity_mps: Vector3::new(0.1, 0.01, 0.0),
            yaw_rad: 0.49,
            variance: Some(EstimateVariance {
                x_m2: 1.25e-6,
                y_m2: 2.5e-6,
                speed_m2ps2: 3e-4,
                course_rad2: 0.7,
                z_m2: Some(1e-6),
            }),
        };
        let obstacle = EstimateRow {
            id: "post".to_string(),
            kind: RowKind::Obstacle,
            est_yaw_rad: None,
            variance: None,
            ..robot.clone()
        };
        w.row(&robot).unwrap();
        w.row(&obstacle).unwrap();
        w.finish().unwrap();
        let back = read_estimates(&path).unwrap();
        assert_eq!(back, vec![robot.clone(), obstacle]);
        approx::assert_relative_eq!(back[0].plan_error_m(), 0.01, epsilon = 1e-9);
        approx::assert_relative_eq!(
            back[0].plan_sigma_m().unwrap(),
            (3.75e-6f64).sqrt(),
            epsilon = 1e-12
        );
        assert_eq!(back[1].plan_sigma_m(), None);
    }
}
