//! Reading a run's output folder back for plotting.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::{read_text, PlotError};
use crate::model::Model;
use crate::output::{read_estimates, read_trajectory, EstimateRow, RowKind};
use crate::summary::Summary;

/// Largest magnitude of a number the figures draw: what any run writes stays far below (the
/// simulation stops a run whose bodies leave ±1e6 m), and plotters computes its ranges in f32
/// and f64 arithmetic that this keeps finite.
pub const PLOTTABLE: f64 = 1e12;

/// True when `v` is finite and within ±[`PLOTTABLE`].
pub fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() <= PLOTTABLE
}

/// Refuse a JSON file of the folder holding a fractional number beyond ±[`PLOTTABLE`] (whole
/// numbers are counts and seeds, and are not drawn as coordinates).
pub(crate) fn check_plottable_json(path: &Path, text: &str) -> Result<(), PlotError> {
    fn walk(v: &serde_json::Value) -> Option<f64> {
        match v {
            serde_json::Value::Number(n) if n.is_f64() => n.as_f64().filter(|x| !plottable(*x)),
            serde_json::Value::Array(a) => a.iter().find_map(walk),
            serde_json::Value::Object(o) => o.values().find_map(walk),
            _ => None,
        }
    }
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| PlotError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    match walk(&value) {
        Some(bad) => Err(PlotError::Parse {
            path: path.to_path_buf(),
            message: format!("{bad:e} is not a value a run writes (within ±{PLOTTABLE:e})"),
        }),
        None => Ok(()),
    }
}

/// One row of `trajectory.csv` for one body.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t_s: f64,
    /// Position, world frame, m.
    pub position_m: Vector3<f64>,
    /// Velocity, world frame, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Reference position, m (robots).
    pub reference_m: Option<Vector3<f64>>,
    /// Commanded force τ, N (robots).
    pub force_n: Option<Vector3<f64>>,
    /// Water velocity at the body, m/s.
    pub current_mps: Vector3<f64>,
    /// The jets' thrusts (`x_jets` robots), N.
    pub jet_thrusts_n: Option<[f64; 4]>,
}

/// All samples of one body, in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Body id.
    pub id: String,
    /// Robot (true) or obstacle.
    pub robot: bool,
    /// Index among the scenario's robots or obstacles.
    pub index: usize,
    /// Collider radius, m.
    pub radius_m: f64,
    /// Avoidance radius, m.
    pub avoidance_radius_m: f64,
    /// Samples.
    pub samples: Vec<Sample>,
}

/// Refuse row `k` (body `id`) of the CSV at `path` if one of its `numbers` is not plottable.
fn check_row(
    path: &Path,
    k: usize,
    id: &str,
    numbers: impl IntoIterator<Item = f64>,
) -> Result<(), PlotError> {
    match numbers.into_iter().find(|v| !plottable(*v)) {
        Some(bad) => Err(PlotError::Parse {
            path: path.to_path_buf(),
            message: format!(
                "row {} (body `{id}`): {bad:e} is not a value a run writes (finite, within \
                 ±{PLOTTABLE:e})",
                k + 1
            ),
        }),
        None => Ok(()),
    }
}

/// A run's output folder, read back.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The folder.
    pub dir: PathBuf,
    /// The resolved scenario, compiled.
    pub model: Model,
    /// `summary.json`.
    pub summary: Summary,
    /// Robots first (scenario order), then obstacles.
    pub tracks: Vec<Track>,
    /// `estimates.csv` (`noisy` and `camera` runs; empty otherwise).
    pub estimates: Vec<EstimateRow>,
}

impl RunData {
    /// Read `scenario.toml`, `summary.json`, `trajectory.csv` and (if there) `estimates.csv`
    /// of `dir`.
    pub fn load(dir: &Path) -> Result<Self, PlotError> {
        let scenario_path = dir.join("scenario.toml");
        let model = Model::load_with(&scenario_path, &[]).map_err(|e| PlotError::Scenario {
            path: scenario_path.clone(),
            source: Box::new(e),
        })?;
        let summary_path = dir.join("summary.json");
        let text = read_text(&summary_path)?;
        check_plottable_json(&summary_path, &text)?;
        let summary = Summary::from_json(&text).map_err(|e| PlotError::Parse {
            path: summary_path.clone(),
            message: e.to_string(),
        })?;
        let mut tracks: Vec<Track> = model
            .robots()
            .iter()
            .enumerate()
            .map(|(i, r)| Track {
                id: r.id.clone(),
                robot: true,
                index: i,
                radius_m: r.plant.collision_radius_m,
                avoidance_radius_m: r.plant.avoidance_radius_m,
                samples: Vec::new(),
            })
            .collect();
        tracks.extend(model.obstacles().iter().enumerate().map(|(j, o)| Track {
            id: o.id.clone(),
            robot: false,
            index: j,
            radius_m: o.geometry.radius_m(),
            avoidance_radius_m: o.avoidance_radius_m,
            samples: Vec::new(),
        }));
        let csv = dir.join("trajectory.csv");
        if csv.exists() {
            let rows = read_trajectory(&csv).map_err(|e| PlotError::Parse {
                path: csv.clone(),
                message: e.to_string(),
            })?;
            for (k, row) in rows.into_iter().enumerate() {
                let numbers = [row.t_s, row.yaw_rad]
                    .into_iter()
                    .chain(row.position_m.iter().copied())
                    .chain(row.velocity_mps.iter().copied())
                    .chain(row.current_mps.iter().copied())
                    .chain(row.reference_m.iter().flat_map(|v| v.iter().copied()))
                    .chain(row.command_n.iter().flat_map(|v| v.iter().copied()));
                check_row(&csv, k, &row.id, numbers)?;
                let robot = row.kind == RowKind::Robot;
                let Some(track) = tracks
                    .iter_mut()
                    .find(|t| t.robot == robot && t.id == row.id)
                else {
                    return Err(PlotError::Parse {
                        path: csv.clone(),
                        message: format!("body `{}` is not in scenario.toml", row.id),
                    });
                };
                track.samples.push(Sample {
                    t_s: row.t_s,
                    position_m: row.position_m,
                    velocity_mps: row.velocity_mps,
                    yaw_rad: row.yaw_rad,
                    reference_m: row.reference_m,
                    force_n: row.command_n,
                    current_mps: row.current_mps,
                    jet_thrusts_n: row.jet_thrusts_n,
                });
            }
        }
        let csv = dir.join("estimates.csv");
        let estimates = if csv.exists() {
            let rows = read_estimates(&csv).map_err(|e| PlotError::Parse {
                path: csv.clone(),
                message: e.to_string(),
            })?;
            for (k, row) in rows.iter().enumerate() {
                let numbers = row
                    .est_position_m
                    .iter()
                    .chain(row.est_velocity_mps.iter())
                    .chain(row.position_m.iter())
                    .chain(row.velocity_mps.iter())
                    .copied()
                    .chain(row.est_yaw_rad);
                check_row(&csv, k, &row.id, numbers)?;
            }
            rows
        } else {
            Vec::new()
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            model,
            summary,
            tracks,
            estimates,
        })
    }

    /// The robots' tracks.
    pub fn robots(&self) -> impl Iterator<Item = &Track> {
        self.tracks.iter().filter(|t| t.robot)
    }

    /// The obstacles' tracks.
    pub fn obstacles(&self) -> impl Iterator<Item = &Track> {
        self.tracks.iter().filter(|t| !t.robot)
    }

    /// Body pairs to measure: every robot–robot and robot–obstacle pair (indices into `tracks`).
    pub fn pairs(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for a in 0..self.tracks.len() {
            for b in a + 1..self.tracks.len() {
                if self.tracks[a].robot {
                    out.push((a, b));
                }
            }
        }
        out
    }

    /// Number of pairs.
    pub fn pair_count(&self) -> usize {
        self.pairs().len()
    }

    /// Samples per body (the shortest track's length).
    pub fn steps(&self) -> usize {
        self.tracks
            .iter()
            .map(|t| t.samples.len())
            .min()
            .unwrap_or(0)
    }

    /// Time span of the samples, s.
    pub fn time_range_s(&self) -> (f64, f64) {
        let n = self.steps();
        match self.tracks.first() {
            Some(t) if n > 0 => (t.samples[0].t_s, t.samples[n - 1].t_s),
            _ => (0.0, self.model.duration_s()),
        }
    }
}
