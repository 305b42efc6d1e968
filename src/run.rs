//! Running a scenario to its output folder: `scenario.toml` (resolved), `trajectory.csv`
//! (streamed), `summary.json` (written at the start marked incomplete, and again at the end).
//! However the run ends — finished, interrupted, or failed — the folder is left readable.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::frames::FrameDataset;
use crate::metrics::{PairSummary, RobotSummary};
use crate::output::{self, CsvStream, OutputError, TrackerRow, TrajectoryRow, TrajectoryWriter};
use crate::scenario::Scenario;
use crate::sim::SimError;
use crate::sim::{CapturedFrame, FrameObservation, Simulation, StepRecord};

/// Why a run could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulation could not be set up (the world, or the camera's renderer).
    #[error("{0}")]
    Setup(#[from] SimError),
    /// The camera failed while drawing a frame.
    #[error("{0}")]
    Camera(String),
    /// Outputs could not be written.
    #[error("cannot write outputs: {0}")]
    Output(#[from] OutputError),
    /// A `--dump-qp` request names no robot of the scenario.
    #[error("--dump-qp {robot}:{step}: no robot `{robot}` in the scenario (ids: {ids})")]
    UnknownRobot {
        /// As requested.
        robot: String,
        /// As requested.
        step: u64,
        /// The scenario's robot ids.
        ids: String,
    },
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Still running (a summary left by a run that died).
    Running,
    /// The whole duration was simulated.
    Complete,
    /// Stopped early by an interrupt (Ctrl-C).
    Interrupted,
    /// Stopped early by an error.
    Failed,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Seed used.
    pub seed: u64,
    /// How the run ended.
    pub status: RunStatus,
    /// True only when the whole duration was simulated.
    pub complete: bool,
    /// Why the run stopped early, if it did.
    pub stop_reason: Option<String>,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Control steps simulated.
    pub control_steps: u64,
    /// Physics steps simulated.
    pub physics_steps: u64,
    /// Wall-clock time of the run, s (not deterministic).
    pub wall_time_s: f64,
    /// Simulated seconds per wall-clock second (not deterministic).
    pub real_time_factor: f64,
    /// Physical contacts over all robot–robot and robot–obstacle pairs.
    pub contacts: u64,
    /// Robot contacts with the pool's walls or floor.
    pub wall_contacts: u64,
    /// Minimum clearance over all pairs, m.
    pub min_clearance_m: Option<f64>,
    /// Per robot.
    pub robots: Vec<RobotSummary>,
    /// Per pair.
    pub pairs: Vec<PairSummary>,
    /// The vision tracker against ground truth (camera runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracker: Option<crate::sim::TrackerStats>,
    /// What drew the camera frames (`wgpu: <adapter>` or `raycast (CPU)`), if any were drawn.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera_renderer: Option<String>,
    /// Camera frames written to `frames/` (`--frames-every`), if asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames_written: Option<usize>,
}

/// A request to write the QP robot `robot` solved at control step `step` (0-based).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QpDumpRequest {
    /// Robot id (or 0-based index).
    pub robot: String,
    /// Control step, 0-based.
    pub step: u64,
}

impl std::str::FromStr for QpDumpRequest {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (robot, step) = s
            .rsplit_once(':')
            .ok_or_else(|| format!("`{s}`: expected ROBOT:STEP, e.g. robot-1:120"))?;
        let step = step
            .trim()
            .parse::<u64>()
            .map_err(|_| format!("`{s}`: STEP must be a whole number of control steps"))?;
        if robot.trim().is_empty() {
            return Err(format!("`{s}`: ROBOT is empty"));
        }
        Ok(Self {
            robot: robot.trim().to_string(),
            step,
        })
    }
}

impl QpDumpRequest {
    /// The robot's index in `scenario`: by id, else as a 0-based index.
    pub fn robot_index(&self, scenario: &Scenario) -> Option<usize> {
        (0..scenario.robots.len())
            .find(|&i| scenario.robot_id(i) == self.robot)
            .or_else(|| {
                self.robot
                    .parse::<usize>()
                    .ok()
                    .filter(|&i| i < scenario.robots.len())
            })
    }
}

/// Options of [`run_scenario`].
#[derive(Default)]
pub struct RunOptions {
    /// QPs to write as `qp_<robot>_<step>.json` (see [`crate::control::QpDump`]).
    pub dump_qp: Vec<QpDumpRequest>,
    /// Set from another thread (a Ctrl-C handler) to stop the run early.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Called after each control step with (steps done, steps in all).
    pub progress: Option<Box<dyn FnMut(u64, u64)>>,
    /// Write every k-th camera frame with its labels into `frames/` (see [`FrameDataset`]).
    pub frames_every: Option<u64>,
}

/// Simulate `scenario` and write its outputs into `out_dir`; returns the final summary.
///
/// The summary's `status` tells how it ended; an `Err` means the outputs could not be written
/// or the world not built (a partial summary is still left when possible).
pub fn run_scenario(
    scenario: &Scenario,
    out_dir: &Path,
    mut options: RunOptions,
) -> Result<RunSummary, RunError> {
    let started = Instant::now();
    let mut dumps: Vec<(usize, u64, String)> = Vec::new();
    for d in &options.dump_qp {
        let i = d
            .robot_index(scenario)
            .ok_or_else(|| RunError::UnknownRobot {
                robot: d.robot.clone(),
                step: d.step,
                ids: (0..scenario.robots.len())
                    .map(|i| scenario.robot_id(i))
                    .collect::<Vec<_>>()
                    .join(", "),
            })?;
        dumps.push((i, d.step, scenario.robot_id(i)));
    }
    output::create_dir(out_dir)?;
    output::write_atomic(
        &out_dir.join("scenario.toml"),
        crate::scenario::resolved_toml(scenario)
            .map_err(|e| OutputError::Serialize {
                what: "scenario.toml".to_string(),
                message: e.to_string(),
            })?
            .as_bytes(),
    )?;
    let summary_path = out_dir.join("summary.json");
    let mut sim = Simulation::new(scenario)?;
    let frames_every = options
        .frames_every
        .or(scenario.outputs.frames_every.map(u64::from));
    let mut tracker_csv = if scenario.sensing.mode == crate::scenario::SensingMode::Camera {
        sim.keep_observations();
        Some(CsvStream::create(
            &out_dir.join("tracker.csv"),
            output::TRACKER_HEADER,
        )?)
    } else {
        None
    };
    let mut frames = match frames_every {
        Some(k) => {
            sim.record_frames(k)?;
            Some(FrameDataset::create(&out_dir.join("frames"))?)
        }
        None => None,
    };
    tracing::info!(
        scenario = %scenario.name,
        seed = scenario.seed,
        control_steps = scenario.control_steps(),
        out = %out_dir.display(),
        "run started"
    );
    output::write_json(
        &summary_path,
        &summarize(&sim, RunStatus::Running, None, 0.0),
    )?;

    let trajectory_path = out_dir.join("trajectory.csv");
    let mut writer = if scenario.outputs.trajectory {
        Some(TrajectoryWriter::create(&trajectory_path)?)
    } else {
        None
    };
    let robot_ids: Vec<String> = (0..scenario.robots.len())
        .map(|i| scenario.robot_id(i))
        .collect();
    let obstacle_ids: Vec<String> = (0..scenario.obstacles.len())
        .map(|j| scenario.obstacle_id(j))
        .collect();
    let total = scenario.control_steps();
    let every = u64::from(scenario.outputs.trajectory_every.max(1));

    let mut stop: Option<(RunStatus, String)> = None;
    while !sim.finished() {
        if options
            .interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
        {
            stop = Some((RunStatus::Interrupted, "interrupted".to_string()));
            break;
        }
        let k = sim.control_steps_done();
        let record = sim.step();
        if let Some(fault) = sim.fault() {
            stop = Some((RunStatus::Failed, fault.to_string()));
            break;
        }
        if let Some(csv) = tracker_csv.as_mut() {
            let observations = sim.take_observations();
            if let Err(e) = write_observations(csv, &observations, &robot_ids, &obstacle_ids) {
                tracing::error!(error = %e, "cannot write tracker.csv; stopping the run");
                stop = Some((RunStatus::Failed, e.to_string()));
                break;
            }
        }
        if let Some(ds) = frames.as_mut() {
            if let Err(e) = write_frames(ds, sim.take_frames()) {
                tracing::error!(error = %e, "cannot write a camera frame; stopping the run");
                stop = Some((RunStatus::Failed, e.to_string()));
                break;
            }
        }
        for (i, step, id) in &dumps {
            if *step == k {
                let path = out_dir.join(format!("qp_{id}_{k}.json"));
                match sim.last_qp(*i) {
                    Some(qp) => output::write_json(&path, &qp)?,
                    None => {
                        tracing::warn!(robot = %id, step = k, "no QP to dump: the controller solves none")
                    }
                }
            }
        }
        if let Some(w) = writer.as_mut() {
            if k % every == 0 {
                if let Err(e) = write_rows(w, &record, &robot_ids, &obstacle_ids) {
                    tracing::error!(error = %e, "cannot write the trajectory; stopping the run");
                    stop = Some((RunStatus::Failed, e.to_string()));
                    break;
                }
            }
        }
        if let Some(p) = options.progress.as_mut() {
            p(k + 1, total);
        }
    }

    let wall_s = started.elapsed().as_secs_f64();
    let (status, reason) = match stop {
        Some((s, r)) => (s, Some(r)),
        None => (RunStatus::Complete, None),
    };
    let mut summary = summarize(&sim, status, reason, wall_s);
    summary.frames_written = frames.as_ref().map(FrameDataset::frames);
    tracing::info!(
        scenario = %scenario.name,
        status = ?summary.status,
        sim_time_s = summary.sim_time_s,
        wall_time_s = wall_s,
        contacts = summary.contacts,
        "run ended"
    );
    // Whatever happened, leave the trajectory so far and the summary readable.
    let finish = writer.map(TrajectoryWriter::finish).transpose();
    let finish_tracker = tracker_csv.map(CsvStream::finish).transpose();
    output::write_json(&summary_path, &summary)?;
    finish?;
    finish_tracker?;
    Ok(summary)
}

fn write_observations(
    csv: &mut CsvStream,
    observations: &[FrameObservation],
    robot_ids: &[String],
    obstacle_ids: &[String],
) -> Result<(), OutputError> {
    use crate::sensing::{ObservationStatus, RejectReason};
    for o in observations {
        let bodies = o
            .report
            .robots
            .iter()
            .zip(robot_ids)
            .map(|(b, id)| (b, id, "robot"));
        let bodies = bodies.chain(
            o.report
                .obstacles
                .iter()
                .zip(obstacle_ids)
                .map(|(b, id)| (b, id, "obstacle")),
        );
        for (k, (b, id, kind)) in bodies.enumerate() {
            let status = match b.status {
                ObservationStatus::Accepted => "accepted",
                ObservationStatus::Restarted => "restarted",
                ObservationStatus::Missed => "missed",
                ObservationStatus::Outlier { .. } => "outlier",
                ObservationStatus::Rejected(RejectReason::Area) => "rejected-area",
                ObservationStatus::Rejected(RejectReason::Template) => "rejected-template",
                ObservationStatus::Rejected(RejectReason::OffPlane) => "rejected-off-plane",
                ObservationStatus::Rejected(RejectReason::Occluded) => "rejected-occluded",
            };
            let seen = !matches!(b.status, ObservationStatus::Missed);
            csv.line(&output::tracker_line(&TrackerRow {
                t_s: o.report.t_s,
                id,
                kind,
                status,
                fix_m: b.fix_m,
                pixel_px: seen.then(|| [b.detection.pixel_px.x, b.detection.pixel_px.y]),
                true_m: o.truth_m.get(k).copied().unwrap_or_default(),
            }))?;
        }
    }
    Ok(())
}

fn write_frames(ds: &mut FrameDataset, frames: Vec<CapturedFrame>) -> Result<(), OutputError> {
    for f in frames {
        ds.add_frame(f.index, f.t_s, &f.image, &f.camera, &f.bodies)?;
    }
    Ok(())
}

/// What [`write_frame_dataset`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FramesSummary {
    /// Frames written.
    pub frames: usize,
    /// Simulated time when the last one was taken, s.
    pub sim_time_s: f64,
    /// What drew them (`wgpu: <adapter>` or `raycast (CPU)`).
    pub renderer: String,
}

/// Simulate `scenario` (its controllers, sensing and all) and write every `every`-th camera
/// frame with its labels into `out_dir` (a [`FrameDataset`]), stopping after `count` frames if
/// given, at the end of the run otherwise. Nothing else is written.
pub fn write_frame_dataset(
    scenario: &Scenario,
    out_dir: &Path,
    every: u64,
    count: Option<usize>,
    interrupt: Option<Arc<AtomicBool>>,
) -> Result<FramesSummary, RunError> {
    let mut sim = Simulation::new(scenario)?;
    sim.record_frames(every)?;
    let mut ds = FrameDataset::create(out_dir)?;
    let limit = count.unwrap_or(usize::MAX);
    let mut last_t_s = 0.0;
    while !sim.finished() && ds.frames() < limit {
        if interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst)) {
            break;
        }
        sim.step();
        if let Some(fault) = sim.fault() {
            return Err(RunError::Camera(fault.to_string()));
        }
        for f in sim.take_frames() {
            if ds.frames() >= limit {
                break;
            }
            last_t_s = f.t_s;
            ds.add_frame(f.index, f.t_s, &f.image, &f.camera, &f.bodies)?;
        }
    }
    Ok(FramesSummary {
        frames: ds.frames(),
        sim_time_s: last_t_s,
        renderer: sim.frame_source().unwrap_or_default(),
    })
}

fn write_rows(
    w: &mut TrajectoryWriter,
    r: &StepRecord,
    robot_ids: &[String],
    obstacle_ids: &[String],
) -> Result<(), OutputError> {
    for (i, s) in r.robots.iter().enumerate() {
        w.row(&TrajectoryRow {
            t_s: r.t_s,
            id: &robot_ids[i],
            kind: "robot",
            position_m: s.position_m,
            velocity_mps: s.velocity_mps,
            yaw_rad: s.yaw_rad,
            reference_m: r.references_m.get(i).copied(),
            command_n: r.commands.get(i).map(|c| c.force_n),
            current_mps: r.robot_currents_mps.get(i).copied().unwrap_or_default(),
        })?;
    }
    for (j, s) in r.obstacles.iter().enumerate() {
        w.row(&TrajectoryRow {
            t_s: r.t_s,
            id: &obstacle_ids[j],
            kind: "obstacle",
            position_m: s.position_m,
            velocity_mps: s.velocity_mps,
            yaw_rad: s.yaw_rad,
            reference_m: None,
            command_n: None,
            current_mps: r.obstacle_currents_mps.get(j).copied().unwrap_or_default(),
        })?;
    }
    Ok(())
}

fn summarize(
    sim: &Simulation<'_>,
    status: RunStatus,
    stop_reason: Option<String>,
    wall_time_s: f64,
) -> RunSummary {
    let m = sim.metrics();
    let model = sim.model();
    RunSummary {
        scenario: model.name.clone(),
        seed: model.seed,
        status,
        complete: status == RunStatus::Complete,
        stop_reason,
        sim_time_s: sim.time_s(),
        control_steps: sim.control_steps_done(),
        physics_steps: sim.physics_steps_done(),
        wall_time_s,
        real_time_factor: if wall_time_s > 0.0 {
            sim.time_s() / wall_time_s
        } else {
            0.0
        },
        contacts: m.total_contacts(),
        wall_contacts: m.wall_contacts(),
        min_clearance_m: m.min_clearance_m(),
        robots: m.robot_summaries(),
        pairs: m.pair_summaries(),
        tracker: sim.tracker_stats(),
        camera_renderer: sim.frame_source(),
        frames_written: None,
    }
}

/// One variant's summary in the combined `summary.json` of a scenario with variants.
#[derive(Debug, Clone, Serialize)]
pub struct VariantSummary {
    /// Variant name.
    pub name: String,
    /// Its run's summary.
    #[serde(flatten)]
    pub summary: RunSummary,
}

/// The combined `summary.json` of a scenario with `[[variants]]`.
#[derive(Debug, Clone, Serialize)]
pub struct VariantsSummary {
    /// Scenario name.
    pub scenario: String,
    /// Seed used.
    pub seed: u64,
    /// True when every variant completed.
    pub complete: bool,
    /// Each variant, in file order.
    pub variants: Vec<VariantSummary>,
}

/// Why a scenario with variants could not be run.
#[derive(Debug, thiserror::Error)]
pub enum VariantsError {
    /// A variant's overrides do not make a valid scenario.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// A run failed.
    #[error("variant {name}: {source}")]
    Run {
        /// The variant.
        name: String,
        /// Why.
        source: RunError,
    },
    /// The combined summary could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// Run every variant of `scenario` into `out_dir/<name>/` and write the combined summary.
///
/// Variants are validated before any runs. `make_options` gives each run its options.
pub fn run_variants(
    scenario: &Scenario,
    out_dir: &Path,
    mut make_options: impl FnMut(&str) -> RunOptions,
) -> Result<VariantsSummary, VariantsError> {
    let variants: Vec<(String, Scenario)> = scenario
        .variants
        .iter()
        .map(|v| Ok((v.name.clone(), scenario.variant(v)?)))
        .collect::<Result<_, crate::scenario::ScenarioError>>()?;
    output::create_dir(out_dir)?;
    let mut combined = VariantsSummary {
        scenario: scenario.name.clone(),
        seed: scenario.seed,
        complete: false,
        variants: Vec::new(),
    };
    for (name, s) in &variants {
        let summary =
            run_scenario(s, &out_dir.join(name), make_options(name)).map_err(|source| {
                VariantsError::Run {
                    name: name.clone(),
                    source,
                }
            })?;
        let stopped = !summary.complete;
        combined.variants.push(VariantSummary {
            name: name.clone(),
            summary,
        });
        output::write_json(&out_dir.join("summary.json"), &combined)?;
        if stopped {
            break;
        }
    }
    combined.complete = combined.variants.len() == variants.len()
        && combined.variants.iter().all(|v| v.summary.complete);
    output::write_json(&out_dir.join("summary.json"), &combined)?;
    Ok(combined)
}

/// The default output folder of a scenario: `runs/<name>/`.
pub fn default_out_dir(scenario: &Scenario) -> PathBuf {
    PathBuf::from("runs").join(&scenario.name)
}
