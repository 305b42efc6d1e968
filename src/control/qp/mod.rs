//! The MPC's quadratic program (eq 13–18, 33) in two forms, and the clarabel wrapper.
//!
//! clarabel solves min ½ xᵀPx + qᵀx s.t. Ax + s = b, s ∈ K (P upper-triangular CSC; a
//! `NonnegativeConeT` row means Ax ≤ b, a `ZeroConeT` row Ax = b). The cost of both forms is
//! (eq 13–14, one slack ε shared by every soft row)
//!
//! J = Σ_{j=1..Np} Σ_axes Q (p_j − p_ref,j)² + Q_v (v_j − v_ref,j)² + Σ_{i<Nc} R Δτ_i² + Λ ε² + λ ε,
//!
//! subject to Δτ_min ≤ Δτ_i ≤ Δτ_max and τ_min ≤ τ_i ≤ τ_max for i < Nc (eq 16–18, hard),
//! n·v_{k+j} ≥ β_j − ε for every VO row (eq 30–32, soft) and ε ≥ 0.
//!
//! * **Condensed** (eq 14–15): x = (ΔU, ε), ΔU axis-major (x[a·Nc + i] = Δτ_i on axis a);
//!   P = 2 blockdiag(Θ_pᵀQΘ_p + Θ_vᵀQ_vΘ_v + R I) is dense per axis; the τ and VO rows are
//!   dense lower-triangular in ΔU.
//! * **Sparse**: x = per axis (p_1..p_Np, v_1..v_Np, τ_0..τ_{Nc−1}), then ε; the model is 2·Np
//!   equality rows per axis; every other row has at most three entries.
//!
//! [`QpSolver`] keeps the clarabel solver between steps and only overwrites its data when the
//! sparsity pattern (and cones) are unchanged (presolve is always off so this is allowed).
//!
//! This module holds the problem's types and layout; `assembly` builds both forms, `rows` keeps
//! the condensed rows by their structure (what the dual active-set method in `active_set`
//! reads, and what the condensed CSC matrix A is written from), `solver` wraps clarabel and
//! `dump` writes a step's QP as JSON ([`QpDump`]).

mod active_set;
mod assembly;
mod dump;
mod rows;
mod solver;
mod unconstrained;

pub use active_set::{dual_active_set, ActiveSetSolution, ActiveSetStatus};
pub use dump::{ConeDump, CscDump, QpDump, SettingsDump};
use rows::CondensedRows;
pub use solver::{QpSolution, QpSolver, SolverOptions};

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::model::Prediction;
pub use crate::scenario::QpForm;

impl QpForm {
    /// The concrete form for a QP of `dims` axes, control horizon `nc` and `vo_rows` soft VO
    /// rows in all (`Auto` resolved).
    pub fn resolve(self, dims: usize, nc: usize, vo_rows: usize) -> QpForm {
        match self {
            QpForm::Auto if dims * nc * (vo_rows + nc) <= 700 => QpForm::Condensed,
            QpForm::Auto => QpForm::Sparse,
            f => f,
        }
    }
}

/// A soft velocity half-plane over the horizon: n·v_{k+j} ≥ bound_j − ε on each posed step j
/// (eq 30–32; every step j = 1..=Np unless `steps` thins them, see [`vo_steps`]), or,
/// `incremental`, n·(v_{k+j} − v_{k+j'}) ≥ bound_j − ε with j' the posed step before j (eq 28;
/// j' = j − 1 when every step is posed).
#[derive(Debug, Clone, PartialEq)]
pub struct VoRow {
    /// Unit normal n in the world frame (unplanned axes ignored).
    pub normal: Vector3<f64>,
    /// β_j for j = 1..=Np, m/s (absolute velocity: n·v_obs is already added).
    pub bound_mps: Vec<f64>,
    /// Rows after the first bound the change of n·v from the previous posed step (the first
    /// row is absolute).
    pub incremental: bool,
    /// The horizon steps the half-plane is posed on, 0-based (index j − 1 of v_{k+j}),
    /// increasing, within 0..Np: one QP row each.
    pub steps: Vec<usize>,
    /// How much of ε each of its rows gives way by, in (0, 1]: n·v ≥ β − w·ε (1: eq 13's one
    /// shared slack).
    pub slack_weight: f64,
}

/// The horizon steps (0-based, as [`VoRow::steps`]) a VO half-plane is posed on with row stride
/// `stride` ≥ 1, prediction horizon `np` and control horizon `nc`: every step while the plan's
/// force still moves, v_{k+1} … v_{k+Nc}, then every `stride`-th, v_{k+Nc+stride},
/// v_{k+Nc+2·stride}, …, and always the last, v_{k+Np}; `stride` 1 poses every step.
///
/// Why those: the early rows are the ones the next commands answer to, and thinning them lets
/// the plan put its escape off to a later posed step, replan after one step, and put it off
/// again (in a 100-robot circle swap, rows on v_{k+1}, v_{k+5}, v_{k+9}, … gave 25× the
/// contacts). After the control horizon the force is held, so each axis's predicted velocity
/// relaxes monotonically to a steady state (eq 9's first-order model): for one cone a tail row
/// between two posed steps is then nearly implied by them. Not in a crowd, where the slack is
/// bought: with rows on v_{k+1}..v_{k+Nc} and v_{k+Np} only, the 100-robot crossing touched.
pub fn vo_steps(np: usize, nc: usize, stride: usize) -> Vec<usize> {
    let stride = stride.max(1);
    let head = if np == 0 { 0 } else { nc.clamp(1, np) };
    let mut steps: Vec<usize> = (0..head).collect();
    if let Some(&last_head) = steps.last() {
        steps.extend((last_head + stride..np).step_by(stride));
    }
    if np > 0 && steps.last() != Some(&(np - 1)) {
        steps.push(np - 1);
    }
    steps
}

/// Cost weights of one QP, per world axis (only the planned axes are read).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpWeights {
    /// Position weight Q (possibly adaptive), 1/m².
    pub q_position_pm2: [f64; 3],
    /// Velocity weight Q_v, s²/m².
    pub q_velocity_s2pm2: [f64; 3],
    /// Δτ weight R, 1/N².
    pub r_dtau_pn2: [f64; 3],
    /// Quadratic slack penalty Λ, s²/m².
    pub slack_quadratic_s2pm2: f64,
    /// Linear slack penalty λ, s/m.
    pub slack_linear_spm: f64,
}

/// Input bounds, per world axis, N (eq 16–18).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QpBounds {
    /// Δτ lower bound, N.
    pub dtau_min_n: [f64; 3],
    /// Δτ upper bound, N.
    pub dtau_max_n: [f64; 3],
    /// τ lower bound, N.
    pub tau_min_n: [f64; 3],
    /// τ upper bound, N.
    pub tau_max_n: [f64; 3],
}

/// Everything one QP is built from.
#[derive(Debug, Clone, Copy)]
pub struct QpSpec<'a> {
    /// The condensed prediction (also gives ξ₀ and the model to the sparse form).
    pub prediction: &'a Prediction,
    /// Reference positions at k+1..=k+Np, m.
    pub reference_position_m: &'a [Vector3<f64>],
    /// Reference velocities at k+1..=k+Np, m/s.
    pub reference_velocity_mps: &'a [Vector3<f64>],
    /// Cost weights.
    pub weights: &'a QpWeights,
    /// Input bounds.
    pub bounds: &'a QpBounds,
    /// Soft VO rows.
    pub vo_rows: &'a [VoRow],
}

/// One assembled QP in clarabel's form (buffers are reused between steps).
#[derive(Debug, Clone)]
pub struct QpProblem {
    /// The formulation (never `Auto`: resolved at assembly).
    pub form: QpForm,
    /// Planned axes.
    pub dims: usize,
    /// Prediction horizon.
    pub np: usize,
    /// Control horizon.
    pub nc: usize,
    /// Number of VO half-planes.
    pub n_vo: usize,
    /// Soft VO rows in all (Σ over the half-planes of their posed steps; n_vo · Np when every
    /// step is posed).
    pub vo_rows: usize,
    /// τ_{k−1} per planned axis, N (the sparse form needs it to recover Δτ_0).
    pub last_force_n: Vec<f64>,
    /// Upper triangle of P.
    pub p: CscMatrix<f64>,
    /// Linear cost q.
    pub q: Vec<f64>,
    /// Constraint matrix A (left unwritten by [`QpProblem::assemble_rows_only`] until
    /// [`QpProblem::ensure_a`]).
    pub a: CscMatrix<f64>,
    /// Right-hand side b.
    pub b: Vec<f64>,
    /// Cones of the rows of A, in order.
    pub cones: Vec<SupportedConeT<f64>>,
    /// The condensed form's rows by their structure (the dual active-set method reads these).
    rows: CondensedRows,
    /// True while `a` lags `rows` ([`QpProblem::assemble_rows_only`]; [`QpProblem::ensure_a`]).
    a_stale: bool,
}

/// The part of a QP solution the controller uses.
#[derive(Debug, Clone, PartialEq)]
pub struct QpPlan {
    /// Δτ_i, i < Nc, world vectors (unplanned axes zero), N.
    pub dtau_n: Vec<Vector3<f64>>,
    /// The slack ε, m/s.
    pub slack_mps: f64,
}

impl Default for QpProblem {
    fn default() -> Self {
        Self {
            form: QpForm::Condensed,
            dims: 0,
            np: 0,
            nc: 0,
            n_vo: 0,
            vo_rows: 0,
            last_force_n: Vec::new(),
            p: CscMatrix::zeros((0, 0)),
            q: Vec::new(),
            a: CscMatrix::zeros((0, 0)),
            b: Vec::new(),
            cones: Vec::new(),
            rows: CondensedRows::default(),
            a_stale: false,
        }
    }
}

impl QpProblem {
    /// Index of ε in x.
    pub fn slack_index(&self) -> usize {
        self.q.len().saturating_sub(1)
    }

    /// True for a condensed problem whose rows are all Ax ≤ b (one kind of cone): the layout the
    /// unconstrained shortcut and the dual active-set method take.
    fn is_condensed_inequalities(&self) -> bool {
        self.form == QpForm::Condensed
            && self
                .cones
                .iter()
                .all(|c| matches!(c, SupportedConeT::NonnegativeConeT(_)))
    }

    /// P, dense and symmetric, from its upper triangle.
    fn dense_p(&self) -> nalgebra::DMatrix<f64> {
        let n = self.p.n;
        let mut p = nalgebra::DMatrix::<f64>::zeros(n, n);
        for c in 0..n {
            for k in self.p.colptr[c]..self.p.colptr[c + 1] {
                let (r, v) = (self.p.rowval[k], self.p.nzval[k]);
                if r < n {
                    p[(r, c)] = v;
                    p[(c, r)] = v;
                }
            }
        }
        p
    }

    /// The objective ½xᵀPx + qᵀx (P given by its upper triangle).
    #[cfg(test)]
    fn objective(&self, x: &[f64]) -> f64 {
        let mut v = 0.0;
        for c in 0..self.p.n {
            for k in self.p.colptr[c]..self.p.colptr[c + 1] {
                let r = self.p.rowval[k];
                let term = self.p.nzval[k] * x[r] * x[c];
                v += if r == c { 0.5 * term } else { term };
            }
        }
        v + self.q.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
    }

    /// True when every entry of P, q, A, b is finite.
    pub fn is_finite(&self) -> bool {
        (!self.a_stale || self.rows.is_finite())
            && self.p.nzval.iter().all(|v| v.is_finite())
            && self.q.iter().all(|v| v.is_finite())
            && self.a.nzval.iter().all(|v| v.is_finite())
            && self.b.iter().all(|v| v.is_finite())
    }

    /// The Δτ plan and ε from a solution `x` of this problem.
    pub fn plan(&self, x: &[f64]) -> QpPlan {
        let per_axis = decode_dtau(
            self.form,
            self.dims,
            self.np,
            self.nc,
            &self.last_force_n,
            x,
        );
        let mut dtau_n = vec![Vector3::zeros(); self.nc];
        for (a, seq) in per_axis.iter().enumerate() {
            for (i, d) in seq.iter().enumerate() {
                dtau_n[i][a] = *d;
            }
        }
        QpPlan {
            dtau_n,
            slack_mps: x.get(self.slack_index()).copied().unwrap_or(0.0),
        }
    }
}

/// Δτ_i per planned axis (`[axis][i]`) from a solution `x` of the given layout.
fn decode_dtau(
    form: QpForm,
    dims: usize,
    np: usize,
    nc: usize,
    last_force_n: &[f64],
    x: &[f64],
) -> Vec<Vec<f64>> {
    let at = |k: usize| x.get(k).copied().unwrap_or(0.0);
    (0..dims)
        .map(|a| match form {
            QpForm::Condensed => (0..nc).map(|i| at(a * nc + i)).collect(),
            // A problem's form is resolved; `Auto` here would be a sparse one.
            QpForm::Sparse | QpForm::Auto => {
                let nb = 2 * np + nc;
                let mut prev = last_force_n.get(a).copied().unwrap_or(0.0);
                (0..nc)
                    .map(|i| {
                        let tau = at(a * nb + 2 * np + i);
                        let d = tau - prev;
                        prev = tau;
                        d
                    })
                    .collect()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::model::ModelParams;
    use clarabel::algebra::TriangularMatrixChecks;

    /// Cost weights for the tests of this module and its files.
    pub(super) fn weights() -> QpWeights {
        QpWeights {
            q_position_pm2: [10.0, 7.0, 5.0],
            q_velocity_s2pm2: [1.0, 0.5, 0.0],
            r_dtau_pn2: [2.0, 1.0, 3.0],
            slack_quadratic_s2pm2: 1e4,
            slack_linear_spm: 1e3,
        }
    }

    /// Δτ and τ bounds for the tests of this module and its files.
    pub(super) fn bounds() -> QpBounds {
        QpBounds {
            dtau_min_n: [-0.3; 3],
            dtau_max_n: [0.3; 3],
            tau_min_n: [-1.5; 3],
            tau_max_n: [1.5; 3],
        }
    }

    fn setup(
        dims: usize,
        np: usize,
        nc: usize,
    ) -> (Prediction, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let pred = Prediction::new(
            &ModelParams::default_controller(),
            dims,
            &Vector3::new(0.1, -0.2, -0.5),
            &Vector3::new(0.05, -0.02, 0.01),
            &Vector3::new(0.2, -0.4, 0.1),
            &Vector3::zeros(),
            0.1,
            np,
            nc,
        );
        let rp: Vec<_> = (1..=np)
            .map(|j| Vector3::new(1.0 + 0.01 * j as f64, 0.5, -0.3))
            .collect();
        let rv = vec![Vector3::new(0.1, 0.0, 0.0); np];
        (pred, rp, rv)
    }

    /// The true cost J of a Δτ plan through the model (no constant dropped).
    fn true_cost(
        pred: &Prediction,
        rp: &[Vector3<f64>],
        rv: &[Vector3<f64>],
        plan: &QpPlan,
    ) -> f64 {
        let w = weights();
        let mut j_cost = 0.0;
        for (a, ax) in pred.axes.iter().enumerate() {
            let du: Vec<f64> = plan.dtau_n.iter().map(|d| d[a]).collect();
            let (p, v) = ax.simulate(&du);
            for j in 0..ax.np() {
                j_cost += w.q_position_pm2[a] * (p[j] - rp[j][a]).powi(2)
                    + w.q_velocity_s2pm2[a] * (v[j] - rv[j][a]).powi(2);
            }
            j_cost += du.iter().map(|d| w.r_dtau_pn2[a] * d * d).sum::<f64>();
        }
        j_cost
    }

    #[test]
    fn vo_steps_keep_the_first_and_the_last() {
        assert_eq!(vo_steps(20, 5, 1), (0..20).collect::<Vec<_>>());
        assert_eq!(vo_steps(20, 5, 4), vec![0, 1, 2, 3, 4, 8, 12, 16, 19]);
        assert_eq!(vo_steps(20, 5, 2).len(), 13);
        assert_eq!(vo_steps(21, 5, 4), vec![0, 1, 2, 3, 4, 8, 12, 16, 20]);
        assert_eq!(vo_steps(20, 5, 20), vec![0, 1, 2, 3, 4, 19]);
        assert_eq!(vo_steps(12, 12, 3), (0..12).collect::<Vec<_>>());
        assert_eq!(vo_steps(1, 1, 1), vec![0]);
    }

    #[test]
    fn both_forms_agree_and_respect_bounds() {
        // The last field: the rows' slack weight (n·v ≥ β − w·ε).
        for (dims, np, nc, stride, incremental, slack_weight) in [
            (2, 20, 10, 1, false, 1.0),
            (3, 12, 12, 1, false, 1.0),
            (2, 8, 3, 1, false, 0.4),
            (2, 20, 5, 4, false, 1.0),
            (2, 20, 5, 3, true, 0.4),
            (2, 20, 2, 6, false, 1.0),
            (3, 12, 4, 5, true, 0.5),
        ] {
            let (pred, rp, rv) = setup(dims, np, nc);
            let vo = vec![
                VoRow {
                    normal: Vector3::new(0.6, -0.8, 0.0),
                    bound_mps: vec![0.03; np],
                    incremental,
                    steps: vo_steps(np, nc, stride),
                    slack_weight,
                },
                VoRow {
                    normal: Vector3::new(-0.8, -0.6, 0.0),
                    bound_mps: vec![-0.05; np],
                    incremental,
                    steps: vo_steps(np, nc, stride),
                    slack_weight,
                },
            ];
            let w = weights();
            let b = bounds();
            let spec = QpSpec {
                prediction: &pred,
                reference_position_m: &rp,
                reference_velocity_mps: &rv,
                weights: &w,
                bounds: &b,
                vo_rows: &vo,
            };
            let last = Vector3::new(0.2, -0.4, 0.1);
            let mut plans = Vec::new();
            for form in [QpForm::Condensed, QpForm::Sparse] {
                let mut qp = QpProblem::default();
                qp.assemble(form, &spec);
                assert!(qp.p.check_format().is_ok());
                assert!(qp.a.check_format().is_ok());
                assert!(qp.p.is_triu());
                assert_eq!(qp.vo_rows, 2 * vo_steps(np, nc, stride).len());
                let mut solver = QpSolver::new(SolverOptions::default());
                let sol = solver.solve(&qp).unwrap();
                assert!(sol.is_usable(), "{form:?}: {:?}", sol.status);
                assert!(qp.objective(&sol.x).is_finite());
                let plan = qp.plan(&sol.x);
                let mut tau = last;
                for d in &plan.dtau_n {
                    tau += d;
                    for a in 0..dims {
                        assert!(d[a] >= b.dtau_min_n[a] - 1e-6 && d[a] <= b.dtau_max_n[a] + 1e-6);
                        assert!(tau[a] >= b.tau_min_n[a] - 1e-6 && tau[a] <= b.tau_max_n[a] + 1e-6);
                    }
                }
                // Every posed row holds up to the slack, through the linear model.
                let vel: Vec<Vec<f64>> = pred
                    .axes
                    .iter()
                    .enumerate()
                    .map(|(a, ax)| {
                        let du: Vec<f64> = plan.dtau_n.iter().map(|d| d[a]).collect();
                        ax.predict(&du).1
                    })
                    .collect();
                let nv = |row: &VoRow, j: usize| -> f64 {
                    (0..dims).map(|a| row.normal[a] * vel[a][j]).sum()
                };
                for row in &vo {
                    for (s, &j) in row.steps.iter().enumerate() {
                        let prev = match s.checked_sub(1) {
                            Some(p) if incremental => nv(row, row.steps[p]),
                            _ => 0.0,
                        };
                        let lhs = nv(row, j) - prev;
                        assert!(
                            lhs >= row.bound_mps[j] - slack_weight * plan.slack_mps - 1e-6,
                            "{form:?} stride {stride} step {j}: {lhs} < {} − {slack_weight}·{}",
                            row.bound_mps[j],
                            plan.slack_mps
                        );
                    }
                }
                plans.push(plan);
            }
            let (c0, c1) = (
                true_cost(&pred, &rp, &rv, &plans[0]),
                true_cost(&pred, &rp, &rv, &plans[1]),
            );
            assert!((c0 - c1).abs() <= 1e-5 * (1.0 + c0.abs()), "{c0} vs {c1}");
            for (d0, d1) in plans[0].dtau_n.iter().zip(&plans[1].dtau_n) {
                // Gap tolerance 1e-6: a force near an active bound sits ~1e-4 N inside it.
                assert!((d0 - d1).norm() < 1e-3, "{d0:?} vs {d1:?}");
            }
        }
    }

    #[test]
    fn reuse_updates_and_matches_a_fresh_solve() {
        let (pred, rp, rv) = setup(2, 20, 10);
        let w = weights();
        let b = bounds();
        let mut kept = QpSolver::new(SolverOptions::default());
        for form in [QpForm::Sparse, QpForm::Condensed] {
            for shift in [0.0, 0.3, -0.2] {
                let rp2: Vec<_> = rp
                    .iter()
                    .map(|p| p + Vector3::new(shift, -shift, 0.0))
                    .collect();
                let spec = QpSpec {
                    prediction: &pred,
                    reference_position_m: &rp2,
                    reference_velocity_mps: &rv,
                    weights: &w,
                    bounds: &b,
                    vo_rows: &[],
                };
                let mut qp = QpProblem::default();
                qp.assemble(form, &spec);
                let a = kept.solve(&qp).unwrap();
                let fresh = QpSolver::new(SolverOptions {
                    reuse: false,
                    ..Default::default()
                })
                .solve(&qp)
                .unwrap();
                assert!(a.is_usable() && fresh.is_usable());
                for (x, y) in a.x.iter().zip(&fresh.x) {
                    assert!((x - y).abs() < 1e-5, "{x} vs {y}");
                }
            }
        }
        assert_eq!(kept.setups, 2);
        assert_eq!(kept.updates, 4);
    }

    #[test]
    fn max_iter_one_is_not_usable_and_dump_serializes() {
        let (pred, rp, rv) = setup(2, 20, 10);
        let w = weights();
        let b = bounds();
        let spec = QpSpec {
            prediction: &pred,
            reference_position_m: &rp,
            reference_velocity_mps: &rv,
            weights: &w,
            bounds: &b,
            vo_rows: &[],
        };
        let mut qp = QpProblem::default();
        qp.assemble(QpForm::Condensed, &spec);
        let mut solver = QpSolver::new(SolverOptions {
            max_iter: 1,
            reuse: true,
        });
        let out = solver.solve(&qp);
        let sol = out.as_ref().unwrap();
        assert!(!sol.is_usable());
        let dump = solver.dump(&qp, &out);
        let text = serde_json::to_string(&dump).unwrap();
        let back: QpDump = serde_json::from_str(&text).unwrap();
        assert_eq!(back.status, "MaxIterations");
        assert_eq!(back.a.nzval.len(), qp.a.nzval.len());
        assert!(!back.settings.0.verbose && !back.settings.0.presolve_enable);
    }
}
