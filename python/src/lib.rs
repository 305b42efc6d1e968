//! `shoal._shoal`: shoal's stepping API for Python (the package `shoal` re-exports it; its
//! docstrings and `shoal/_shoal.pyi` are the reference).
//!
//! A [`Simulation`] wraps one [`shoal::Simulation`]; every step runs with the GIL released, so
//! Python threads may step several simulations at once. Numbers come out as numpy arrays and
//! dicts; the summary is `summary.json`'s content through serde ([`pythonize`]). Scenario
//! problems raise `shoal.ScenarioError` with the CLI's located message
//! (`file:line:col: field: …`); a failure while running raises `shoal.SimulationError`, or,
//! when a Python controller raised, that controller's own exception.

mod controller;
mod convert;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use shoal::actuation::CommandLimits;
use shoal::control::Command;
use shoal::{Model, Override, RunOptions, ScenarioError as CoreScenarioError, SimError};

use controller::{clear_pending, take_pending, PyController};
use convert::{extract_vec3, neighbour_ids, observation_dict, override_pairs, rows3, state_dict};

create_exception!(
    shoal,
    ScenarioError,
    PyValueError,
    "A scenario file or override that is not valid; the message is the CLI's, located as \
     `file:line:col: field: what was expected`."
);
create_exception!(
    shoal,
    SimulationError,
    PyRuntimeError,
    "A simulation that cannot go on: it is finished, an earlier step failed, or its camera \
     could not draw."
);

/// The scenario files shipped with shoal, by name (their path under `scenarios/` without
/// `.toml`), so the package runs them without a checkout.
const BUILTIN_SCENARIOS: &[(&str, &str)] = &[
    (
        "crossing_obstacle",
        include_str!("../../scenarios/crossing_obstacle.toml"),
    ),
    (
        "paper/fig07_ampc_vs_mpc",
        include_str!("../../scenarios/paper/fig07_ampc_vs_mpc.toml"),
    ),
    (
        "paper/fig10_single_obstacle",
        include_str!("../../scenarios/paper/fig10_single_obstacle.toml"),
    ),
    (
        "paper/fig11_3d_formation",
        include_str!("../../scenarios/paper/fig11_3d_formation.toml"),
    ),
    (
        "paper/fig12_formation",
        include_str!("../../scenarios/paper/fig12_formation.toml"),
    ),
    (
        "paper/fig12f_no_member_avoidance",
        include_str!("../../scenarios/paper/fig12f_no_member_avoidance.toml"),
    ),
    (
        "paper/fig14_pool_single",
        include_str!("../../scenarios/paper/fig14_pool_single.toml"),
    ),
    (
        "paper/fig17_pool_formation",
        include_str!("../../scenarios/paper/fig17_pool_formation.toml"),
    ),
    (
        "pool_formation",
        include_str!("../../scenarios/pool_formation.toml"),
    ),
    (
        "scale/circle_10",
        include_str!("../../scenarios/scale/circle_10.toml"),
    ),
    (
        "scale/circle_100",
        include_str!("../../scenarios/scale/circle_100.toml"),
    ),
    (
        "scale/circle_30",
        include_str!("../../scenarios/scale/circle_30.toml"),
    ),
    (
        "scale/crossing_10",
        include_str!("../../scenarios/scale/crossing_10.toml"),
    ),
    (
        "scale/crossing_100",
        include_str!("../../scenarios/scale/crossing_100.toml"),
    ),
    (
        "scale/crossing_30",
        include_str!("../../scenarios/scale/crossing_30.toml"),
    ),
    (
        "scale/formations_10",
        include_str!("../../scenarios/scale/formations_10.toml"),
    ),
    (
        "scale/formations_100",
        include_str!("../../scenarios/scale/formations_100.toml"),
    ),
    (
        "scale/formations_30",
        include_str!("../../scenarios/scale/formations_30.toml"),
    ),
    (
        "scale/gap_10",
        include_str!("../../scenarios/scale/gap_10.toml"),
    ),
    (
        "scale/gap_100",
        include_str!("../../scenarios/scale/gap_100.toml"),
    ),
    (
        "scale/gap_30",
        include_str!("../../scenarios/scale/gap_30.toml"),
    ),
    (
        "single_line",
        include_str!("../../scenarios/single_line.toml"),
    ),
];

fn scenario_error(e: CoreScenarioError) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

/// The Python exception for a simulation error; `t_s` is the time of a failed step, for
/// the note on a Python controller's own exception.
fn sim_error(py: Python<'_>, e: SimError, t_s: f64) -> PyErr {
    match e {
        SimError::Scenario(e) => scenario_error(e),
        SimError::UnknownRobot { .. }
        | SimError::BadCommand { .. }
        | SimError::SnapshotMismatch { .. } => PyValueError::new_err(e.to_string()),
        SimError::Controller { ref robot, .. } => match take_pending() {
            Some(err) => {
                // PEP 678 notes (3.11+) say where the exception came from, keeping its type.
                let value = err.value(py);
                if value.hasattr("add_note").unwrap_or(false) {
                    let _ = value.call_method1(
                        "add_note",
                        (format!(
                            "raised by the controller of {robot} at t = {t_s} s"
                        ),),
                    );
                }
                err
            }
            None => SimulationError::new_err(e.to_string()),
        },
        _ => SimulationError::new_err(e.to_string()),
    }
}

/// An RGB image as an (H, W, 3) uint8 array.
fn image_array<'py>(py: Python<'py>, image: &image::RgbImage) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = image.dimensions();
    let array = numpy::PyArray1::from_slice(py, image.as_raw());
    Ok(numpy::PyArrayMethods::reshape(&array, [h as usize, w as usize, 3])?.into_any())
}

fn poisoned<T>(_: T) -> PyErr {
    SimulationError::new_err("the simulation was left inconsistent by a panic")
}

/// Compile `pairs` into overrides and load the model (GIL released: parsing and validation).
fn load_model(py: Python<'_>, source: Source, pairs: Vec<(String, String)>) -> PyResult<Model> {
    py.detach(move || {
        let refs: Vec<(&str, &str)> = pairs
            .iter()
            .map(|(p, v)| (p.as_str(), v.as_str()))
            .collect();
        let overrides = Override::parse_pairs(&refs)?;
        match source {
            Source::File(path) => Model::load_with(&path, &overrides),
            Source::Text { text, file } => Model::from_toml(&text, &file, &overrides),
        }
    })
    .map_err(scenario_error)
}

/// Where a scenario comes from.
enum Source {
    File(PathBuf),
    Text { text: String, file: String },
}

/// A run in progress, stepped one control period at a time.
///
/// Simulation(path, overrides=None, seed=None)
///
/// `path` is a scenario file; `overrides` a dict of `--set` paths to values
/// (`{"sensing.mode": "truth", "robots[0].start_m": [0.4, 1.0, -0.3]}`); `seed` replaces the
/// scenario's seed. A bad file or override raises `ScenarioError` with the CLI's located
/// message. In `camera` mode the renderer starts here.
#[pyclass(module = "shoal", name = "Simulation")]
struct PySimulation {
    /// A mutex only to make the class `Sync`: `&mut self` methods reach it without locking,
    /// `&self` ones can never find it held (the class's borrow flag excludes them).
    sim: Mutex<shoal::Simulation>,
}

impl PySimulation {
    fn build(py: Python<'_>, model: Model) -> PyResult<Self> {
        let sim = py
            .detach(|| shoal::Simulation::new(&model))
            .map_err(|e| sim_error(py, e, 0.0))?;
        Ok(Self {
            sim: Mutex::new(sim),
        })
    }

    fn lock(&self) -> PyResult<MutexGuard<'_, shoal::Simulation>> {
        self.sim.lock().map_err(poisoned)
    }

    fn get_mut(&mut self) -> PyResult<&mut shoal::Simulation> {
        self.sim.get_mut().map_err(poisoned)
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (path, overrides = None, seed = None))]
    fn new(
        py: Python<'_>,
        path: PathBuf,
        overrides: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let model = load_model(py, Source::File(path), override_pairs(overrides, seed)?)?;
        Self::build(py, model)
    }

    /// A simulation of scenario TOML `text` (`file` names it in error messages, `<string>`
    /// by default).
    #[staticmethod]
    #[pyo3(signature = (text, file = None, overrides = None, seed = None))]
    fn from_toml(
        py: Python<'_>,
        text: String,
        file: Option<String>,
        overrides: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let file = file.unwrap_or_else(|| "<string>".to_string());
        let model = load_model(
            py,
            Source::Text { text, file },
            override_pairs(overrides, seed)?,
        )?;
        Self::build(py, model)
    }

    /// Advance `n` control periods (fewer if the run finishes first) with the GIL released;
    /// returns how many were taken. Raises `SimulationError` if the run is already finished
    /// or failed earlier, and a Python controller's own exception if it raised.
    #[pyo3(signature = (n = 1))]
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<u64> {
        let sim = self.get_mut()?;
        let mut done = 0;
        while done < n {
            if done > 0 && sim.finished() {
                break;
            }
            clear_pending();
            let t_s = sim.time_s();
            py.detach(|| sim.step())
                .map_err(|e| sim_error(py, e, t_s))?;
            done += 1;
            py.check_signals()?;
        }
        Ok(done)
    }

    /// True once the scenario's duration has been simulated.
    #[getter]
    fn finished(&self) -> PyResult<bool> {
        Ok(self.lock()?.finished())
    }

    /// Simulated time, s.
    #[getter]
    fn time_s(&self) -> PyResult<f64> {
        Ok(self.lock()?.time_s())
    }

    /// Control steps taken so far.
    #[getter]
    fn control_steps(&self) -> PyResult<u64> {
        Ok(self.lock()?.control_steps_done())
    }

    /// Control period T, s.
    #[getter]
    fn control_period_s(&self) -> PyResult<f64> {
        Ok(self.lock()?.model().control_period_s())
    }

    /// The scenario's duration, s.
    #[getter]
    fn duration_s(&self) -> PyResult<f64> {
        Ok(self.lock()?.model().duration_s())
    }

    /// The scenario's seed.
    #[getter]
    fn seed(&self) -> PyResult<u64> {
        Ok(self.lock()?.model().seed())
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> PyResult<String> {
        Ok(self.lock()?.model().name().to_string())
    }

    /// The robots' ids, in scenario order.
    #[getter]
    fn robot_ids(&self) -> PyResult<Vec<String>> {
        Ok(self
            .lock()?
            .model()
            .robots()
            .iter()
            .map(|r| r.id.clone())
            .collect())
    }

    /// The obstacles' ids, in scenario order.
    #[getter]
    fn obstacle_ids(&self) -> PyResult<Vec<String>> {
        Ok(self
            .lock()?
            .model()
            .obstacles()
            .iter()
            .map(|o| o.id.clone())
            .collect())
    }

    /// Physical contacts so far of robot–robot and robot–obstacle pairs (the summary's
    /// `contacts`, without building the summary).
    #[getter]
    fn contacts(&self) -> PyResult<u64> {
        Ok(self.lock()?.metrics().total_contacts())
    }

    /// Robot–wall contacts so far (the summary's `wall_contacts`).
    #[getter]
    fn wall_contacts(&self) -> PyResult<u64> {
        Ok(self.lock()?.metrics().wall_contacts())
    }

    /// What draws the camera frames (`wgpu: <adapter>`, `raycast (CPU)`), or None without a camera.
    #[getter]
    fn frame_source(&self) -> PyResult<Option<String>> {
        Ok(self.lock()?.frame_source())
    }

    /// Every body's true state now, robots then obstacles in scenario order: a dict of
    /// `t_s`, `ids`, `is_robot` (n,), `position_m` (n, 3), `velocity_mps` (n, 3),
    /// `yaw_rad` (n,) and `yaw_rate_radps` (n,).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let sim = self.lock()?;
        state_dict(py, sim.model(), &sim.state())
    }

    /// What robot `robot_id`'s controller sees at the next step: a dict of `t_s`, `period_s`,
    /// `robot` (its estimate: `position_m`, `velocity_mps`, `yaw_rad`, `yaw_rate_radps`),
    /// `avoidance_radius_m`, `reference` (`position_m` and `velocity_mps` (h + 1, 3) at
    /// t + k·T, `yaw_rad`), `neighbours` (obstacles then the other robots: `ids`,
    /// `position_m`, `velocity_mps`, `avoidance_radius_m`, `is_robot`) and `last_force_n`.
    /// `horizon` (h) defaults to what its controller asks for.
    #[pyo3(signature = (robot_id, horizon = None))]
    fn observation<'py>(
        &self,
        py: Python<'py>,
        robot_id: &str,
        horizon: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let sim = self.lock()?;
        let t_s = sim.time_s();
        let obs = match horizon {
            Some(h) => sim.observation_with_horizon(robot_id, h),
            None => sim.observation(robot_id),
        }
        .map_err(|e| sim_error(py, e, t_s))?;
        let i = sim
            .robot_index(robot_id)
            .map_err(|e| sim_error(py, e, t_s))?;
        let ids = PyTuple::new(py, neighbour_ids(sim.model(), i))?;
        observation_dict(py, &obs.input(), &ids)
    }

    /// The last camera frame as an (H, W, 3) uint8 array, or None before the first frame or
    /// without a camera (`camera` mode, or after `film`).
    fn camera_frame<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let sim = self.lock()?;
        sim.camera_frame()
            .map(|image| image_array(py, image))
            .transpose()
    }

    /// The scene as the scenario's camera sees it now, as an (H, W, 3) uint8 array, drawn
    /// without stepping or changing the run (a run without a camera starts one for this).
    fn render<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let sim = self.get_mut()?;
        let image = py
            .detach(|| sim.draw_frame())
            .map_err(|e| sim_error(py, e, 0.0))?;
        image_array(py, &image)
    }

    /// Draw every `every`-th camera frame even when the controllers' sensing is not the
    /// camera (for `camera_frame()` and rendering); starts the scenario's camera if needed.
    #[pyo3(signature = (every = 1))]
    fn film(&mut self, py: Python<'_>, every: u64) -> PyResult<()> {
        let sim = self.get_mut()?;
        py.detach(|| sim.film(every))
            .map_err(|e| sim_error(py, e, 0.0))
    }

    /// Drive robot `robot_id` by a world-frame force (N, shape (3,)) and yaw torque (N m)
    /// from the next step on, instead of any controller, until changed. The actuation still
    /// saturates it. A wrong shape or a non-finite value raises `ValueError` and changes nothing.
    #[pyo3(signature = (robot_id, force_n, torque_z_nm = 0.0))]
    fn set_command(
        &mut self,
        py: Python<'_>,
        robot_id: &str,
        force_n: &Bound<'_, PyAny>,
        torque_z_nm: f64,
    ) -> PyResult<()> {
        let force_n = extract_vec3(py, force_n, "force_n")?;
        let sim = self.get_mut()?;
        let t_s = sim.time_s();
        sim.set_command(
            robot_id,
            Command {
                force_n,
                torque_z_nm,
            },
        )
        .map_err(|e| sim_error(py, e, t_s))
    }

    /// Put `controller` on robot `robot_id` from the next step on: any callable
    /// `controller(observation) -> (force_n, torque_z_nm)` (the observation as
    /// `observation()` gives it, with `horizon` reference steps beyond the present one).
    /// `None` puts the scenario's built-in controller back (fresh). An exception raised
    /// inside it comes out of `step` as it is (with a note naming the robot); so does a
    /// malformed answer (`TypeError`) or a non-finite one (`ValueError`), and the run is then
    /// failed. The callable must not call back into this simulation. A snapshot carries the
    /// same callable, not a copy.
    #[pyo3(signature = (robot_id, controller, horizon = 0))]
    fn set_controller(
        &mut self,
        py: Python<'_>,
        robot_id: &str,
        controller: &Bound<'_, PyAny>,
        horizon: usize,
    ) -> PyResult<()> {
        let sim = self.get_mut()?;
        let t_s = sim.time_s();
        if controller.is_none() {
            return sim
                .set_builtin_controller(robot_id)
                .map_err(|e| sim_error(py, e, t_s));
        }
        if !controller.is_callable() {
            return Err(PyTypeError::new_err(format!(
                "a controller is a callable `controller(observation) -> (force_n, torque_z_nm)`, \
                 got {}",
                convert::type_name(controller)
            )));
        }
        let i = sim
            .robot_index(robot_id)
            .map_err(|e| sim_error(py, e, t_s))?;
        let ids = PyTuple::new(py, neighbour_ids(sim.model(), i))?.unbind();
        sim.set_controller(
            robot_id,
            Box::new(PyController::new(controller.clone().unbind(), horizon, ids)),
        )
        .map_err(|e| sim_error(py, e, t_s))
    }

    /// The force and torque bounds robot `robot_id`'s actuation produces without saturating:
    /// a dict of `force_min_n` (3,), `force_max_n` (3,) and `torque_max_nm`.
    fn command_limits<'py>(&self, py: Python<'py>, robot_id: &str) -> PyResult<Bound<'py, PyDict>> {
        let sim = self.lock()?;
        let i = sim
            .robot_index(robot_id)
            .map_err(|e| sim_error(py, e, 0.0))?;
        let limits = CommandLimits::of(&sim.model().robots()[i].actuation);
        let d = PyDict::new(py);
        d.set_item(
            "force_min_n",
            numpy::PyArray1::from_slice(py, &limits.force_min_n),
        )?;
        d.set_item(
            "force_max_n",
            numpy::PyArray1::from_slice(py, &limits.force_max_n),
        )?;
        d.set_item("torque_max_nm", limits.torque_max_nm)?;
        Ok(d)
    }

    /// Each robot's reference position now, (robots, 3) m.
    fn reference_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let sim = self.lock()?;
        let n = sim.model().robots().len();
        let mut rows = Vec::with_capacity(n);
        for r in sim.model().robots() {
            let obs = sim
                .observation_with_horizon(&r.id, 0)
                .map_err(|e| sim_error(py, e, 0.0))?;
            rows.push(obs.reference.position_m[0]);
        }
        rows3(py, rows.into_iter())
    }

    /// A copy of the whole run (bodies, contacts, currents, filters, random streams,
    /// controllers, metrics); `restore` it into any simulation of the same scenario.
    fn snapshot(&self) -> PyResult<PySnapshot> {
        let sim = self.lock()?;
        Ok(PySnapshot {
            time_s: sim.time_s(),
            snapshot: Mutex::new(sim.snapshot()),
        })
    }

    /// Go back (or forward) to `snapshot`; it steps on to the same bytes. A snapshot of
    /// another scenario raises `ValueError`. A snapshot may be restored any number of times.
    fn restore(&mut self, py: Python<'_>, snapshot: &PySnapshot) -> PyResult<()> {
        let copy = snapshot.snapshot.lock().map_err(poisoned)?.clone();
        let sim = self.get_mut()?;
        let t_s = sim.time_s();
        sim.restore(copy).map_err(|e| sim_error(py, e, t_s))
    }

    /// Start again at t = 0 with the built-in controllers; with `seed`, under that seed
    /// (the camera's renderer then starts again too).
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        let sim = self.get_mut()?;
        py.detach(|| sim.reset(seed))
            .map_err(|e| sim_error(py, e, 0.0))
    }

    /// The summary so far, as `summary.json` holds it (a dict): `complete` once finished,
    /// `failed` after an error, else `running`.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let summary = self.lock()?.summary();
        Ok(pythonize::pythonize(py, &summary)?)
    }

    fn __repr__(&self) -> PyResult<String> {
        let sim = self.lock()?;
        Ok(format!(
            "<shoal.Simulation {} seed={} t={:.3}/{} s>",
            sim.model().name(),
            sim.model().seed(),
            sim.time_s(),
            sim.model().duration_s()
        ))
    }
}

/// A copy of a simulation's whole state, taken by `Simulation.snapshot()`.
#[pyclass(module = "shoal", name = "Snapshot", frozen)]
struct PySnapshot {
    time_s: f64,
    snapshot: Mutex<shoal::Snapshot>,
}

#[pymethods]
impl PySnapshot {
    /// Simulated time of the snapshot, s.
    #[getter]
    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn __repr__(&self) -> String {
        format!("<shoal.Snapshot t={:.3} s>", self.time_s)
    }
}

/// Run scenario `path` into folder `out` as `shoal run` does (variants too) and return its
/// summary (the dict `summary.json` holds). `out` defaults to `runs/<scenario name>/`;
/// `plots` writes plots/, run.gif and report.html after the run (`--no-plots` is
/// `plots=False`); `frames_every` keeps every k-th camera frame with its labels in frames/.
/// The GIL is released while it runs; Ctrl-C stops the run (its folder says `interrupted`)
/// and raises `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (path, out = None, overrides = None, seed = None, *, plots = true, frames_every = None))]
fn run<'py>(
    py: Python<'py>,
    path: PathBuf,
    out: Option<PathBuf>,
    overrides: Option<&Bound<'py, PyAny>>,
    seed: Option<u64>,
    plots: bool,
    frames_every: Option<u64>,
) -> PyResult<Bound<'py, PyAny>> {
    let model = load_model(py, Source::File(path), override_pairs(overrides, seed)?)?;
    let out_dir = out.unwrap_or_else(|| shoal::run::default_out_dir(&model));
    let interrupt = Arc::new(AtomicBool::new(false));
    let options = {
        let interrupt = Arc::clone(&interrupt);
        move || RunOptions {
            interrupt: Some(Arc::clone(&interrupt)),
            // After each step, a look for Ctrl-C (only the main thread sees signals).
            progress: Some(Box::new({
                let interrupt = Arc::clone(&interrupt);
                move |_, _| {
                    if Python::attach(|py| py.check_signals()).is_err() {
                        interrupt.store(true, Ordering::SeqCst);
                    }
                }
            })),
            frames_every,
            ..RunOptions::default()
        }
    };
    let result = py.detach(|| -> Result<serde_json::Value, String> {
        let value = if model.variants().is_empty() {
            shoal::run_model(&model, &out_dir, options())
                .map_err(|e| e.to_string())
                .and_then(|s| serde_json::to_value(&s).map_err(|e| e.to_string()))?
        } else {
            shoal::run_variants(&model, &out_dir, |_| options())
                .map_err(|e| e.to_string())
                .and_then(|s| serde_json::to_value(&s).map_err(|e| e.to_string()))?
        };
        if plots {
            if let Err(e) = shoal::plot::plot_run(&out_dir) {
                tracing::warn!("plots not written: {e}");
            }
        }
        Ok(value)
    });
    if interrupt.load(Ordering::SeqCst) {
        return Err(PyKeyboardInterrupt::new_err(format!(
            "the run was interrupted; its outputs are in {}",
            out_dir.display()
        )));
    }
    let value = result.map_err(SimulationError::new_err)?;
    Ok(pythonize::pythonize(py, &value)?)
}

/// The names of the scenario files shipped with shoal (`builtin_scenario(name)` gives one).
#[pyfunction]
fn builtin_scenarios() -> Vec<&'static str> {
    BUILTIN_SCENARIOS.iter().map(|(name, _)| *name).collect()
}

/// The TOML text of the shipped scenario `name` (e.g. `"pool_formation"`, the main job);
/// run it with `Simulation.from_toml`.
#[pyfunction]
fn builtin_scenario(name: &str) -> PyResult<&'static str> {
    BUILTIN_SCENARIOS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "no shipped scenario `{name}` (there are: {})",
                builtin_scenarios().join(", ")
            ))
        })
}

#[pymodule]
fn _shoal(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // shoal's warnings (e.g. no GPU adapter: the camera falls back to the CPU ray caster) go
    // to stderr, as the CLI's do; SHOAL_LOG sets the level (`SHOAL_LOG=shoal=debug`).
    let filter = tracing_subscriber::EnvFilter::try_from_env("SHOAL_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("shoal=warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    let py = m.py();
    m.add_class::<PySimulation>()?;
    m.add_class::<PySnapshot>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_scenario, m)?)?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
