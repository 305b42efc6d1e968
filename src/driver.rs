//! The one loop that drives a simulation to its end, and the observers that watch it.
//!
//! `shoal run`, `shoal frames`, `shoal check` (and its repro pictures) and the benches all
//! step through [`drive`]; what each of them does with a run (write the trajectory, keep camera
//! frames, draw a progress bar, record a trail) is an [`Observer`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::output::OutputError;
use crate::sim::Simulation;
use crate::summary::{RunStatus, Summary};

/// Whether the run goes on after an observer has seen a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// This observer has all it wants: stop the run here.
    Stop,
}

/// Something that watches a run: told after every control step, and once at the end.
pub trait Observer {
    /// After each control step ([`Simulation::last_step`], [`Simulation::frames`]).
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError>;
    /// Once, however the run ended, with its final summary.
    fn finish(&mut self, _sim: &Simulation, _summary: &Summary) -> Result<(), OutputError> {
        Ok(())
    }
}

/// How [`drive`] ended a run besides the simulation's own status.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ending {
    /// The whole duration was simulated.
    Finished,
    /// An observer stopped it ([`Flow::Stop`]).
    StoppedByObserver,
    /// The interrupt flag was raised (Ctrl-C, SIGTERM).
    Interrupted,
    /// The simulation or an observer failed; the reason.
    Failed(String),
}

/// Step `sim` until it finishes, `interrupt` is raised, an observer stops it, or something
/// fails; then tell every observer. Returns the final summary (its `status` and `stop_reason`
/// say how it ended; its wall-clock fields cover the whole loop) and how it ended.
pub fn drive(
    sim: &mut Simulation,
    observers: &mut [&mut dyn Observer],
    interrupt: Option<&AtomicBool>,
) -> (Summary, Ending, Result<(), OutputError>) {
    let started = Instant::now();
    let mut ending = Ending::Finished;
    'run: while !sim.finished() {
        if interrupt.is_some_and(|f| f.load(Ordering::SeqCst)) {
            ending = Ending::Interrupted;
            break;
        }
        if let Err(e) = sim.step() {
            ending = Ending::Failed(e.to_string());
            break;
        }
        for o in observers.iter_mut() {
            match o.step(sim) {
                Ok(Flow::Continue) => {}
                Ok(Flow::Stop) => {
                    ending = Ending::StoppedByObserver;
                    break 'run;
                }
                Err(e) => {
                    tracing::error!(error = %e, "cannot write the outputs; stopping the run");
                    ending = Ending::Failed(e.to_string());
                    break 'run;
                }
            }
        }
    }
    let mut summary = sim.summary();
    match &ending {
        Ending::Interrupted => {
            summary.status = RunStatus::Interrupted;
            summary.stop_reason = Some("interrupted".to_string());
        }
        Ending::Failed(reason) => {
            summary.status = RunStatus::Failed;
            summary.stop_reason = Some(reason.clone());
        }
        Ending::Finished | Ending::StoppedByObserver => {}
    }
    summary.complete = summary.status == RunStatus::Complete;
    summary.wall_time_s = started.elapsed().as_secs_f64();
    summary.real_time_factor = if summary.wall_time_s > 0.0 {
        summary.sim_time_s / summary.wall_time_s
    } else {
        0.0
    };
    // Every observer is told, even when one of them fails: each leaves its file readable.
    let mut finished = Ok(());
    for o in observers.iter_mut() {
        let r = o.finish(sim, &summary);
        if finished.is_ok() {
            finished = r;
        }
    }
    (summary, ending, finished)
}

/// An observer that calls `f(steps done, steps in all)` after every step (a progress bar).
pub struct Progress<F: FnMut(u64, u64)>(pub F);

impl<F: FnMut(u64, u64)> Observer for Progress<F> {
    fn step(&mut self, sim: &Simulation) -> Result<Flow, OutputError> {
        (self.0)(sim.control_steps_done(), sim.model().control_steps());
        Ok(Flow::Continue)
    }
}
