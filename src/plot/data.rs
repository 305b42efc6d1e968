//! Reading a run's output folder back for plotting.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::{io_err, PlotError};
use crate::output::TRAJECTORY_HEADER;
use crate::scenario::Scenario;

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

/// A run's output folder, read back.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The folder.
    pub dir: PathBuf,
    /// The resolved scenario.
    pub scenario: Scenario,
    /// `summary.json` as JSON.
    pub summary: serde_json::Value,
    /// Robots first (scenario order), then obstacles.
    pub tracks: Vec<Track>,
}

fn parse_err(path: &Path, line: usize, message: impl Into<String>) -> PlotError {
    PlotError::Parse {
        path: path.to_path_buf(),
        message: format!("line {line}: {}", message.into()),
    }
}

impl RunData {
    /// Read `scenario.toml`, `summary.json` and `trajectory.csv` of `dir`.
    pub fn load(dir: &Path) -> Result<Self, PlotError> {
        let scenario_path = dir.join("scenario.toml");
        let scenario = crate::scenario::load_scenario(&scenario_path, &[]).map_err(|e| {
            PlotError::Scenario {
                path: scenario_path.clone(),
                source: Box::new(e),
            }
        })?;
        let summary_path = dir.join("summary.json");
        let text = std::fs::read_to_string(&summary_path).map_err(io_err(&summary_path))?;
        let summary = serde_json::from_str(&text).map_err(|e| PlotError::Parse {
            path: summary_path.clone(),
            message: e.to_string(),
        })?;
        let mut tracks: Vec<Track> = (0..scenario.robots.len())
            .map(|i| Track {
                id: scenario.robot_id(i),
                robot: true,
                index: i,
                radius_m: scenario.robots[i].plant.collision_radius_m,
                avoidance_radius_m: scenario.robots[i].plant.avoidance_radius_m,
                samples: Vec::new(),
            })
            .collect();
        tracks.extend((0..scenario.obstacles.len()).map(|j| Track {
            id: scenario.obstacle_id(j),
            robot: false,
            index: j,
            radius_m: scenario.obstacles[j].radius_m,
            avoidance_radius_m: scenario.obstacles[j].avoidance_radius(),
            samples: Vec::new(),
        }));
        let csv = dir.join("trajectory.csv");
        if csv.exists() {
            let text = std::fs::read_to_string(&csv).map_err(io_err(&csv))?;
            parse_trajectory(&csv, &text, &mut tracks)?;
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            scenario,
            summary,
            tracks,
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
            _ => (0.0, self.scenario.duration_s),
        }
    }
}

fn parse_trajectory(path: &Path, text: &str, tracks: &mut [Track]) -> Result<(), PlotError> {
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header.trim() != TRAJECTORY_HEADER {
        return Err(parse_err(path, 1, "not a shoal trajectory header"));
    }
    let columns = TRAJECTORY_HEADER.split(',').count();
    for (n, line) in lines.enumerate() {
        let line_no = n + 2;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != columns {
            return Err(parse_err(
                path,
                line_no,
                format!("{} fields, expected {columns}", f.len()),
            ));
        }
        let num = |k: usize| -> Result<f64, PlotError> {
            f[k].trim()
                .parse::<f64>()
                .map_err(|_| parse_err(path, line_no, format!("`{}` is not a number", f[k])))
        };
        let vec3 = |k: usize| -> Result<Vector3<f64>, PlotError> {
            Ok(Vector3::new(num(k)?, num(k + 1)?, num(k + 2)?))
        };
        let opt3 = |k: usize| -> Result<Option<Vector3<f64>>, PlotError> {
            if f[k].trim().is_empty() {
                Ok(None)
            } else {
                vec3(k).map(Some)
            }
        };
        let robot = f[2] == "robot";
        let Some(track) = tracks.iter_mut().find(|t| t.robot == robot && t.id == f[1]) else {
            return Err(parse_err(
                path,
                line_no,
                format!("body `{}` is not in scenario.toml", f[1]),
            ));
        };
        track.samples.push(Sample {
            t_s: num(0)?,
            position_m: vec3(3)?,
            velocity_mps: vec3(6)?,
            yaw_rad: num(9)?,
            reference_m: opt3(10)?,
            force_n: opt3(13)?,
            current_mps: vec3(16)?,
        });
    }
    Ok(())
}
