//! A Python callable as a robot's [`Controller`].
//!
//! The simulation steps with the GIL released; each control step the controller takes the GIL
//! back, calls `callable(observation)` and reads `(force_n, torque_z_nm)` from its answer. An
//! exception (raised by the callable, or a malformed answer) cannot cross the Rust stepping
//! code, so it is parked in [`PENDING`] and the step fails with [`ControlStatus::Error`]; the
//! binding then raises the parked exception itself from `Simulation.step`.

use std::cell::RefCell;

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PySequence, PyTuple};

use shoal::control::{Command, ControlInput, ControlOutput, ControlStatus, Controller};

use crate::convert::{extract_vec3, observation_dict, type_name};

thread_local! {
    /// The exception of the Python controller that failed the step running on this thread.
    /// A step runs on the thread that called `Simulation.step` (the GIL is released, the
    /// thread is the same), so the binding finds it here when the step returns.
    static PENDING: RefCell<Option<PyErr>> = const { RefCell::new(None) };
}

/// Forget any exception parked on this thread (before a step).
pub fn clear_pending() {
    PENDING.with(|p| p.borrow_mut().take());
}

/// The exception a Python controller raised during the last step on this thread, if any.
pub fn take_pending() -> Option<PyErr> {
    PENDING.with(|p| p.borrow_mut().take())
}

/// A robot's controller written in Python.
pub struct PyController {
    /// `callable(observation) -> (force_n, torque_z_nm)`.
    callable: Py<PyAny>,
    /// Reference samples it wants beyond k = 0.
    horizon: usize,
    /// Its neighbours' ids, in the order of `observation["neighbours"]`.
    neighbour_ids: Py<PyTuple>,
}

impl PyController {
    /// `callable` on a robot whose neighbours are `neighbour_ids`, asking for `horizon` steps.
    pub fn new(callable: Py<PyAny>, horizon: usize, neighbour_ids: Py<PyTuple>) -> Self {
        Self {
            callable,
            horizon,
            neighbour_ids,
        }
    }

    /// One call of the callable, its answer checked.
    fn call(&self, py: Python<'_>, input: &ControlInput<'_>) -> PyResult<Command> {
        let observation = observation_dict(py, input, self.neighbour_ids.bind(py))?;
        let answer = self.callable.bind(py).call1((observation,))?;
        let malformed = || {
            PyTypeError::new_err(format!(
                "a controller returns (force_n, torque_z_nm): a 3-vector in N and a number in \
                 N m; got {}",
                answer
                    .repr()
                    .map(|r| r.to_string())
                    .unwrap_or_else(|_| type_name(&answer))
            ))
        };
        let pair = answer.cast::<PySequence>().map_err(|_| malformed())?;
        if pair.len()? != 2 || answer.is_instance_of::<pyo3::types::PyString>() {
            return Err(malformed());
        }
        let force_n = extract_vec3(py, &pair.get_item(0)?, "the controller's force_n")?;
        let torque_z_nm: f64 = pair.get_item(1)?.extract().map_err(|_| malformed())?;
        let command = Command {
            force_n,
            torque_z_nm,
        };
        if !command.is_finite() {
            return Err(PyValueError::new_err(format!(
                "the controller returned a non-finite command: force_n = [{}, {}, {}], \
                 torque_z_nm = {torque_z_nm}",
                force_n.x, force_n.y, force_n.z
            )));
        }
        Ok(command)
    }
}

impl Clone for PyController {
    /// A snapshot carries the same callable (not a copy of it): a callable with state of its
    /// own keeps that state across `restore`.
    fn clone(&self) -> Self {
        Python::attach(|py| Self {
            callable: self.callable.clone_ref(py),
            horizon: self.horizon,
            neighbour_ids: self.neighbour_ids.clone_ref(py),
        })
    }
}

impl Controller for PyController {
    fn horizon(&self) -> usize {
        self.horizon
    }

    fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        Python::attach(|py| match self.call(py, input) {
            Ok(command) => ControlOutput::from_command(command),
            Err(e) => {
                let message = e.to_string();
                PENDING.with(|p| *p.borrow_mut() = Some(e));
                ControlOutput {
                    status: ControlStatus::Error(message),
                    ..ControlOutput::from_command(Command::default())
                }
            }
        })
    }
}
