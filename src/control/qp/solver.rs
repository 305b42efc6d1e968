//! The clarabel wrapper: [`QpSolver`] keeps the solver between steps and only overwrites its
//! data when the sparsity pattern and cones are unchanged (presolve is always off, so this is
//! allowed), with the settings every solve uses.

use std::time::Instant;

use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::QpProblem;

/// Options of [`QpSolver`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SolverOptions {
    /// clarabel's iteration limit.
    pub max_iter: u32,
    /// Keep the solver and update its data when the sparsity is unchanged.
    pub reuse: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            max_iter: 200,
            reuse: true,
        }
    }
}

/// A solved (or failed) QP.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// clarabel's status.
    pub status: SolverStatus,
    /// Primal solution.
    pub x: Vec<f64>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Setup (or data update) plus solve, µs of wall clock.
    pub solve_us: f64,
    /// True when the previous solver was updated instead of rebuilt.
    pub reused: bool,
    /// True when the exact unconstrained optimum answered and clarabel was not called
    /// (`QpProblem::unconstrained_optimum`; status `Solved`, 0 iterations).
    pub unconstrained: bool,
    /// True when the dual active-set method solved it and clarabel was not called
    /// (`controller.qp_solver = "dual-active-set"`; status `Solved`, `iterations` its
    /// active-set changes).
    pub active_set: bool,
}

impl QpSolution {
    /// True for Solved/AlmostSolved with a finite x: the only outcomes a controller may use.
    pub fn is_usable(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) && self.x.iter().all(|v| v.is_finite())
    }
}

/// Pattern of the problem the kept solver was built for.
#[derive(Debug, Clone, PartialEq)]
struct Pattern {
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
    a_colptr: Vec<usize>,
    a_rowval: Vec<usize>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Pattern {
    fn matches(&self, qp: &QpProblem) -> bool {
        self.p_colptr == qp.p.colptr
            && self.p_rowval == qp.p.rowval
            && self.a_colptr == qp.a.colptr
            && self.a_rowval == qp.a.rowval
            && self.cones == qp.cones
    }
    fn of(qp: &QpProblem) -> Self {
        Self {
            p_colptr: qp.p.colptr.clone(),
            p_rowval: qp.p.rowval.clone(),
            a_colptr: qp.a.colptr.clone(),
            a_rowval: qp.a.rowval.clone(),
            cones: qp.cones.clone(),
        }
    }
}

/// clarabel, kept between steps.
pub struct QpSolver {
    options: SolverOptions,
    solver: Option<(Pattern, DefaultSolver<f64>)>,
    /// The problem the kept solver was set up with: its equilibration, computed at set-up,
    /// scales every later update, so a copy of the solver is set up from it again.
    setup_qp: Option<QpProblem>,
    /// Solvers built from scratch.
    pub setups: u64,
    /// Steps that only updated the kept solver's data.
    pub updates: u64,
}

impl Clone for QpSolver {
    /// A solver in the same state: set up from the same problem, so that its next solve (which
    /// updates every datum first) gives the same bytes as the original's.
    fn clone(&self) -> Self {
        let solver = self.setup_qp.as_ref().and_then(|qp| {
            DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &qp.cones, self.settings())
                .ok()
                .map(|s| (Pattern::of(qp), s))
        });
        Self {
            options: self.options,
            setup_qp: solver.as_ref().and(self.setup_qp.clone()),
            solver,
            setups: self.setups,
            updates: self.updates,
        }
    }
}

impl std::fmt::Debug for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpSolver")
            .field("options", &self.options)
            .field("setups", &self.setups)
            .field("updates", &self.updates)
            .finish()
    }
}

impl QpSolver {
    /// A solver with `options` (nothing is built before the first solve).
    pub fn new(options: SolverOptions) -> Self {
        Self {
            options,
            solver: None,
            setup_qp: None,
            setups: 0,
            updates: 0,
        }
    }

    /// The settings every solve uses: quiet, no presolve (so data updates stay allowed), gap
    /// tolerance 1e-6, no iterative refinement.
    pub fn settings(&self) -> DefaultSettings<f64> {
        DefaultSettings {
            max_iter: self.options.max_iter,
            verbose: false,
            presolve_enable: false,
            // A duality gap of 1e-6 leaves forces ~1e-4 N from their optimum near active
            // bounds, far below what the actuators resolve; feasibility stays at clarabel's
            // 1e-8 so the bounds hold tightly.
            tol_gap_abs: 1e-6,
            tol_gap_rel: 1e-6,
            // Iterative refinement cost ~30 % of a solve in `benches/mpc.rs` and changed no
            // solution beyond the tolerances.
            iterative_refinement_enable: false,
            ..DefaultSettings::default()
        }
    }

    /// Solve `qp`. `Err` says why no solve ran (non-finite data, a setup error, a panic
    /// inside clarabel); a solve that ran returns its status, usable or not.
    pub fn solve(&mut self, qp: &QpProblem) -> Result<QpSolution, String> {
        if !qp.is_finite() {
            return Err("non-finite QP data".to_string());
        }
        let started = Instant::now();
        let mut reused = false;
        if let (true, Some((pattern, solver))) = (self.options.reuse, self.solver.as_mut()) {
            if pattern.matches(qp) {
                let updated = solver
                    .update_P(&qp.p.nzval)
                    .and_then(|_| solver.update_q(&qp.q))
                    .and_then(|_| solver.update_A(&qp.a.nzval))
                    .and_then(|_| solver.update_b(&qp.b));
                reused = updated.is_ok();
            }
        }
        if !reused {
            self.solver = None;
            self.setup_qp = None;
            let settings = self.settings();
            let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &qp.cones, settings)
            }));
            match built {
                Ok(Ok(s)) => {
                    self.solver = Some((Pattern::of(qp), s));
                    self.setup_qp = self.options.reuse.then(|| qp.clone());
                }
                Ok(Err(e)) => return Err(format!("clarabel setup: {e}")),
                Err(_) => return Err("clarabel setup panicked".to_string()),
            }
            self.setups += 1;
        } else {
            self.updates += 1;
        }
        let Some((_, solver)) = self.solver.as_mut() else {
            return Err("no solver".to_string());
        };
        let solved = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| solver.solve()));
        if solved.is_err() {
            self.solver = None;
            self.setup_qp = None;
            return Err("clarabel solve panicked".to_string());
        }
        let solve_us = started.elapsed().as_secs_f64() * 1e6;
        let sol = &solver.solution;
        Ok(QpSolution {
            status: sol.status,
            x: sol.x.clone(),
            iterations: sol.iterations,
            solve_us,
            reused,
            unconstrained: false,
            active_set: false,
        })
    }
}
