//! `shoal run`: a scenario run into its output folder — `scenario.toml` (resolved),
//! `trajectory.csv`, `estimates.csv` (what the controllers saw, `noisy` and `camera` runs) and
//! `tracker.csv` (streamed), camera frames (`frames/`), QP dumps and
//! `summary.json` (written at the start marked `running`, and again at the end). However the
//! run ends — finished, interrupted, or failed — the folder is left readable.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use serde::Serialize;

use crate::driver::{drive, Flow, Observer, Progress};
use crate::frames::{label_bodies, FrameDataset};
use crate::model::Model;
use crate::output::{
    self, safe_file_name, CsvStream, EstimateRow, FolderKind, FolderPolicy, OutputError, RowKind,
    RunFolder, TrackerRow, TrackerStatus, TrajectoryRow, ESTIMATES_HEADER, TRACKER_HEADER,
    TRAJECTORY_HEADER,
};
use crate::scenario::{ScenarioError, SensingMode};
use crate::sensing::{ObservationStatus, RejectReason};
use crate::sim::{SimError, Simulation};
use crate::summary::{RunStatus, Summary, VariantSummary, VariantsSummary};

/// Why a run could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The simulation could not be set up (the camera's renderer).
    #[error("{0}")]
    Setup(#[from] SimError),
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
    /// The robot's index in `model`: by id, else as a 0-based index.
    pub fn robot_index(&self, model: &Model) -> Option<usize> {
        model.robot_index(&self.robot).or_else(|| {
            self.robot
                .parse::<usize>()
                .ok()
                .filter(|&i| i < model.robots().len())
        })
    }
}

/// Options of [`run_model`].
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
    /// How the output folder is claimed: wait for another shoal in it, write into a folder
    /// that holds other files (see [`RunFolder::create`]).
    pub folder: FolderPolicy,
}

/// The last step's record when it is one of every `every`-th control steps (the rows kept).
fn due_step(sim: &Simulation, every: u64) -> Option<&crate::sim::StepRecord> {
    let k = sim.control_steps_done().checked_sub(1)?;
    k.is_multiple_of(every).then(|| sim.last_step()).flatten()
}

/// Writes `trajectory.csv`: every body's row every `every`-th control step.
struct TrajectoryWriter {
    csv: Option<CsvStream>,
    every: u64,
}

impl Observer for TrajectoryWriter {
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError> {
        let (Some(csv), Some(r)) = (self.csv.as_mut(), due_step(sim, self.every)) else {
            return Ok(Flow::Continue);
        };
        let model = sim.model();
        for ((i, s), robot) in r.robots.iter().enumerate().zip(model.robots()) {
            csv.row(&TrajectoryRow {
                t_s: r.t_s,
                id: robot.id.clone(),
                kind: RowKind::Robot,
                position_m: s.position_m,
                velocity_mps: s.velocity_mps,
                yaw_rad: s.yaw_rad,
                reference_m: r.references_m.get(i).copied(),
                command_n: r.commands.get(i).map(|c| c.force_n),
                current_mps: r.robot_currents_mps.get(i).copied().unwrap_or_default(),
                jet_thrusts_n: r.jet_thrusts_n.get(i).copied().flatten(),
            })?;
        }
        for ((j, s), obstacle) in r.obstacles.iter().enumerate().zip(model.obstacles()) {
            csv.row(&TrajectoryRow {
                t_s: r.t_s,
                id: obstacle.id.clone(),
                kind: RowKind::Obstacle,
                position_m: s.position_m,
                velocity_mps: s.velocity_mps,
                yaw_rad: s.yaw_rad,
                reference_m: None,
                command_n: None,
                current_mps: r.obstacle_currents_mps.get(j).copied().unwrap_or_default(),
                jet_thrusts_n: None,
            })?;
        }
        Ok(Flow::Continue)
    }

    fn finish(&mut self, _sim: &Simulation, _summary: &Summary) -> Result<(), OutputError> {
        self.csv.take().map(CsvStream::finish).transpose().map(drop)
    }
}

/// Writes `estimates.csv` (`noisy` and `camera` runs): what the controllers acted on, beside
/// the truth, every `every`-th control step (the trajectory's rows).
struct EstimateWriter {
    csv: Option<CsvStream>,
    every: u64,
}

impl Observer for EstimateWriter {
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError> {
        let (Some(csv), Some(r)) = (self.csv.as_mut(), due_step(sim, self.every)) else {
            return Ok(Flow::Continue);
        };
        let model = sim.model();
        let e = &r.estimates;
        let robots = r.robots.iter().zip(&e.robots).zip(model.robots());
        for (k, ((s, est), robot)) in robots.enumerate() {
            csv.row(&EstimateRow {
                t_s: r.t_s,
                id: robot.id.clone(),
                kind: RowKind::Robot,
                est_position_m: est.position_m,
                est_velocity_mps: est.velocity_mps,
                est_yaw_rad: Some(est.yaw_rad),
                position_m: s.position_m,
                velocity_mps: s.velocity_mps,
                yaw_rad: s.yaw_rad,
                variance: e.robot_variances.get(k).copied(),
            })?;
        }
        let obstacles = r.obstacles.iter().zip(&e.obstacles).zip(model.obstacles());
        for (k, ((s, est), obstacle)) in obstacles.enumerate() {
            csv.row(&EstimateRow {
                t_s: r.t_s,
                id: obstacle.id.clone(),
                kind: RowKind::Obstacle,
                est_position_m: est.position_m,
                est_velocity_mps: est.velocity_mps,
                est_yaw_rad: None,
                position_m: s.position_m,
                velocity_mps: s.velocity_mps,
                yaw_rad: s.yaw_rad,
                variance: e.obstacle_variances.get(k).copied(),
            })?;
        }
        Ok(Flow::Continue)
    }

    fn finish(&mut self, _sim: &Simulation, _summary: &Summary) -> Result<(), OutputError> {
        self.csv.take().map(CsvStream::finish).transpose().map(drop)
    }
}

/// The tracker.csv status of an observation.
fn tracker_status(status: ObservationStatus) -> TrackerStatus {
    match status {
        ObservationStatus::Accepted => TrackerStatus::Accepted,
        ObservationStatus::Restarted => TrackerStatus::Restarted,
        ObservationStatus::Missed => TrackerStatus::Missed,
        ObservationStatus::Outlier { .. } => TrackerStatus::Outlier,
        ObservationStatus::Rejected(RejectReason::Area) => TrackerStatus::RejectedArea,
        ObservationStatus::Rejected(RejectReason::Template) => TrackerStatus::RejectedTemplate,
        ObservationStatus::Rejected(RejectReason::OffPlane) => TrackerStatus::RejectedOffPlane,
        ObservationStatus::Rejected(RejectReason::Occluded) => TrackerStatus::RejectedOccluded,
    }
}

/// Writes `tracker.csv` (camera runs): every body's outcome in every frame, against the truth.
struct TrackerWriter {
    csv: Option<CsvStream>,
}

impl Observer for TrackerWriter {
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError> {
        let Some(csv) = self.csv.as_mut() else {
            return Ok(Flow::Continue);
        };
        let model = sim.model();
        for f in sim.frames() {
            let Some(report) = &f.report else { continue };
            let bodies = report
                .robots
                .iter()
                .zip(model.robots().iter().map(|r| &r.id))
                .map(|(b, id)| (b, id, RowKind::Robot))
                .chain(
                    report
                        .obstacles
                        .iter()
                        .zip(model.obstacles().iter().map(|o| &o.id))
                        .map(|(b, id)| (b, id, RowKind::Obstacle)),
                );
            let truth = f.robots.iter().chain(&f.obstacles);
            for ((b, id, kind), s) in bodies.zip(truth) {
                let seen = !matches!(b.status, ObservationStatus::Missed);
                csv.row(&TrackerRow {
                    t_s: report.t_s,
                    id: id.clone(),
                    kind,
                    status: tracker_status(b.status),
                    fix_m: b.fix_m,
                    pixel_px: seen.then(|| [b.detection.pixel_px.x, b.detection.pixel_px.y]),
                    true_m: s.position_m,
                })?;
            }
        }
        Ok(Flow::Continue)
    }

    fn finish(&mut self, _sim: &Simulation, _summary: &Summary) -> Result<(), OutputError> {
        self.csv.take().map(CsvStream::finish).transpose().map(drop)
    }
}

/// Writes the kept camera frames with their labels; stops the run after `limit` frames.
struct FrameWriter {
    dataset: FrameDataset,
    limit: usize,
    last_t_s: f64,
}

impl Observer for FrameWriter {
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError> {
        for f in sim.frames() {
            let Some(image) = &f.image else { continue };
            if self.dataset.frames() >= self.limit {
                break;
            }
            let bodies = label_bodies(sim.model(), &f.robots, &f.obstacles);
            self.dataset
                .add_frame(f.index, f.t_s, image, &f.camera, &bodies)?;
            self.last_t_s = f.t_s;
        }
        Ok(if self.dataset.frames() >= self.limit {
            Flow::Stop
        } else {
            Flow::Continue
        })
    }
}

/// The file `--dump-qp` writes for robot `id` at control step `step`: `qp_<id>_<step>.json`,
/// the id made safe for a file name ([`safe_file_name`]).
pub fn qp_dump_file_name(id: &str, step: u64) -> String {
    format!("qp_{}_{step}.json", safe_file_name(id))
}

/// Writes the QPs asked for with `--dump-qp` as `qp_<robot>_<step>.json`.
struct QpDumper {
    dir: PathBuf,
    /// (robot index, control step, robot id).
    requests: Vec<(usize, u64, String)>,
}

impl Observer for QpDumper {
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError> {
        let k = sim.control_steps_done() - 1;
        for (i, step, id) in &self.requests {
            if *step != k {
                continue;
            }
            match sim.last_qp(*i) {
                Some(qp) => {
                    let path = output::join_inside(&self.dir, &qp_dump_file_name(id, k))?;
                    output::write_json(&path, &qp)?
                }
                None => {
                    tracing::warn!(robot = %id, step = k, "no QP to dump: the controller solves none")
                }
            }
        }
        Ok(Flow::Continue)
    }
}

/// Simulate `model` and write its outputs into `out_dir`; returns the final summary.
///
/// The folder is claimed first ([`RunFolder::create`] with `options.folder`: locked, and the
/// outputs of an earlier run removed). The summary's `status` tells how it ended (`failed`
/// with the reason when the simulation or an output failed mid-run); an `Err` means the
/// folder could not be claimed, the outputs could not be started or the final summary not
/// written, or the camera not started (a partial summary is still left when possible).
pub fn run_model(model: &Model, out_dir: &Path, options: RunOptions) -> Result<Summary, RunError> {
    let folder = RunFolder::create(out_dir, FolderKind::Run, options.folder)?;
    run_model_in(model, &folder, options)
}

/// The summary of a run whose loop panicked (a bug in shoal): `failed`, with the panic's
/// message as its stop reason.
pub(crate) fn panicked_summary(sim: &Simulation, panic: &(dyn std::any::Any + Send)) -> Summary {
    let message = panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_default();
    let mut summary = sim.summary();
    summary.status = RunStatus::Failed;
    summary.complete = false;
    summary.stop_reason = Some(format!(
        "internal error (a bug in shoal, please report it): {message}"
    ));
    summary
}

/// [`run_model`] into a folder the caller has claimed (and keeps, to add plots or a log).
pub fn run_model_in(
    model: &Model,
    folder: &RunFolder,
    options: RunOptions,
) -> Result<Summary, RunError> {
    let out_dir = folder.path();
    let mut requests = Vec::new();
    for d in &options.dump_qp {
        let i = d.robot_index(model).ok_or_else(|| RunError::UnknownRobot {
            robot: d.robot.clone(),
            step: d.step,
            ids: model
                .robots()
                .iter()
                .map(|r| r.id.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })?;
        requests.push((i, d.step, model.robots()[i].id.clone()));
    }
    output::write_atomic(
        &out_dir.join("scenario.toml"),
        model.resolved_toml().as_bytes(),
    )?;
    let summary_path = out_dir.join("summary.json");
    let mut sim = Simulation::new(model)?;
    let frames_every =
        options
            .frames_every
            .or(model.scenario().outputs.frames_every.map(u64::from));
    let mut tracker = TrackerWriter {
        csv: match model.sensing_mode() {
            SensingMode::Camera => Some(CsvStream::create(
                &out_dir.join("tracker.csv"),
                TRACKER_HEADER,
            )?),
            _ => None,
        },
    };
    let mut frames = match frames_every {
        Some(k) => {
            sim.film(k)?;
            Some(FrameWriter {
                dataset: FrameDataset::create(&out_dir.join("frames"))?,
                limit: usize::MAX,
                last_t_s: 0.0,
            })
        }
        None => None,
    };
    tracing::info!(
        scenario = %model.name(),
        seed = model.seed(),
        control_steps = model.control_steps(),
        out = %out_dir.display(),
        "run started"
    );
    // The `running` summary reserves room for the final one, which can then overwrite it in
    // place should the disk be full by the end.
    let running = sim.summary();
    let reserve = serde_json::to_string_pretty(&running).map_or(0, |t| t.len()) + 4096;
    output::write_json_reserved(&summary_path, &running, reserve)?;
    let outputs = &model.scenario().outputs;
    let mut trajectory = TrajectoryWriter {
        csv: match outputs.trajectory {
            true => Some(CsvStream::create(
                &out_dir.join("trajectory.csv"),
                TRAJECTORY_HEADER,
            )?),
            false => None,
        },
        every: u64::from(outputs.trajectory_every),
    };
    let mut estimates = EstimateWriter {
        csv: match (outputs.trajectory, model.sensing_mode()) {
            (true, SensingMode::Noisy | SensingMode::Camera) => Some(CsvStream::create(
                &out_dir.join("estimates.csv"),
                ESTIMATES_HEADER,
            )?),
            _ => None,
        },
        every: u64::from(outputs.trajectory_every),
    };
    let mut dumper = QpDumper {
        dir: out_dir.to_path_buf(),
        requests,
    };
    let mut progress = options.progress.map(Progress);
    let mut observers: Vec<&mut dyn Observer> = vec![&mut tracker];
    if let Some(f) = frames.as_mut() {
        observers.push(f);
    }
    observers.push(&mut dumper);
    observers.push(&mut trajectory);
    observers.push(&mut estimates);
    if let Some(p) = progress.as_mut() {
        observers.push(p);
    }
    let interrupt = options.interrupt.as_deref();
    // A panic mid-run is a bug in shoal; the run still ends `failed`, its files whole.
    let driven = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        drive(&mut sim, &mut observers, interrupt)
    }));
    drop(observers);
    let (mut summary, finished) = match driven {
        Ok((summary, _, finished)) => (summary, finished),
        Err(panic) => {
            let summary = panicked_summary(&sim, panic.as_ref());
            let finished = trajectory
                .finish(&sim, &summary)
                .and(estimates.finish(&sim, &summary))
                .and(tracker.finish(&sim, &summary));
            (summary, finished)
        }
    };
    summary.frames_written = frames.as_ref().map(|f| f.dataset.frames());
    tracing::info!(
        scenario = %model.name(),
        status = ?summary.status,
        sim_time_s = summary.sim_time_s,
        wall_time_s = summary.wall_time_s,
        contacts = summary.contacts,
        "run ended"
    );
    // Whatever happened, leave the summary readable.
    output::write_json_or_overwrite(&summary_path, &summary)?;
    finished?;
    Ok(summary)
}

/// What [`write_frame_dataset`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FramesSummary {
    /// How the simulation ended: `complete` (the run or the frame count reached), or
    /// `interrupted`.
    pub status: RunStatus,
    /// Frames written.
    pub frames: usize,
    /// Simulated time when the last one was taken, s.
    pub sim_time_s: f64,
    /// What drew them (`wgpu: <adapter>` or `raycast (CPU)`).
    pub renderer: String,
}

/// Simulate `model` (its controllers, sensing and all) and write every `every`-th camera frame
/// with its labels into `out_dir` (a [`FrameDataset`], claimed like a run's folder with
/// `policy`), stopping after `count` frames if given, at the end of the run otherwise. Beside
/// the frames it writes only `scenario.toml`, the resolved scenario that made them.
pub fn write_frame_dataset(
    model: &Model,
    out_dir: &Path,
    every: u64,
    count: Option<usize>,
    interrupt: Option<Arc<AtomicBool>>,
    policy: FolderPolicy,
) -> Result<FramesSummary, RunError> {
    let folder = RunFolder::create(out_dir, FolderKind::Frames, policy)?;
    output::write_atomic(
        &folder.join("scenario.toml")?,
        model.resolved_toml().as_bytes(),
    )?;
    let mut sim = Simulation::new(model)?;
    sim.film(every)?;
    let mut writer = FrameWriter {
        dataset: FrameDataset::create(folder.path())?,
        limit: count.unwrap_or(usize::MAX),
        last_t_s: 0.0,
    };
    let (summary, _, finished) = drive(&mut sim, &mut [&mut writer], interrupt.as_deref());
    finished?;
    if summary.status == RunStatus::Failed {
        return Err(RunError::Setup(SimError::CameraFrame(
            summary.stop_reason.unwrap_or_default(),
        )));
    }
    Ok(FramesSummary {
        status: summary.status,
        frames: writer.dataset.frames(),
        sim_time_s: writer.last_t_s,
        renderer: sim.frame_source().unwrap_or_default(),
    })
}

/// Why a scenario with variants could not be run.
#[derive(Debug, thiserror::Error)]
pub enum VariantsError {
    /// A variant's overrides do not make a valid scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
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

/// The folder of variant `name` inside its scenario's output folder (the name made safe for
/// a file name, [`safe_file_name`]).
pub fn variant_dir_name(name: &str) -> String {
    safe_file_name(name)
}

/// Run every variant of `model` into `out_dir/<name>/` and write the combined summary.
///
/// Variants are validated before any runs. `make_options` gives each run its options. The
/// top folder is claimed like a run's ([`RunFolder::create`] with the default policy; claim
/// it yourself and call [`run_variants_in`] for another).
pub fn run_variants(
    model: &Model,
    out_dir: &Path,
    make_options: impl FnMut(&str) -> RunOptions,
) -> Result<VariantsSummary, VariantsError> {
    let folder = RunFolder::create(out_dir, FolderKind::Run, FolderPolicy::default())?;
    run_variants_in(model, &folder, make_options)
}

/// [`run_variants`] into a folder the caller has claimed.
pub fn run_variants_in(
    model: &Model,
    folder: &RunFolder,
    mut make_options: impl FnMut(&str) -> RunOptions,
) -> Result<VariantsSummary, VariantsError> {
    let out_dir = folder.path();
    let variants: Vec<(String, Model)> = model
        .variants()
        .iter()
        .map(|v| Ok((v.name.clone(), model.variant(v)?)))
        .collect::<Result<_, ScenarioError>>()?;
    let mut combined = VariantsSummary {
        scenario: model.name().to_string(),
        seed: model.seed(),
        complete: false,
        variants: Vec::new(),
    };
    for (name, m) in &variants {
        let dir = folder.join(&variant_dir_name(name))?;
        let summary =
            run_model(m, &dir, make_options(name)).map_err(|source| VariantsError::Run {
                name: name.clone(),
                source,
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

/// The default output folder of a scenario: `runs/<name>/` (the name made safe for a file
/// name, [`safe_file_name`]).
pub fn default_out_dir(model: &Model) -> PathBuf {
    PathBuf::from("runs").join(safe_file_name(model.name()))
}
