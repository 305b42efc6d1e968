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

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::model::Prediction;
pub use crate::scenario::QpForm;

impl QpForm {
    /// The concrete form for a QP of `dims` axes, horizons `np`/`nc` and `n_vo` VO
    /// half-planes (`Auto` resolved).
    pub fn resolve(self, dims: usize, np: usize, nc: usize, n_vo: usize) -> QpForm {
        match self {
            QpForm::Auto if dims * nc * (n_vo * np + nc) <= 700 => QpForm::Condensed,
            QpForm::Auto => QpForm::Sparse,
            f => f,
        }
    }
}

/// A soft velocity half-plane over the horizon: n·v_{k+j} ≥ bound_j − ε, j = 1..=Np (eq 30–32).
#[derive(Debug, Clone, PartialEq)]
pub struct VoRow {
    /// Unit normal n in the world frame (unplanned axes ignored).
    pub normal: Vector3<f64>,
    /// β_j for j = 1..=Np, m/s (absolute velocity: n·v_obs is already added).
    pub bound_mps: Vec<f64>,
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
    /// Number of VO half-planes (each Np rows).
    pub n_vo: usize,
    /// τ_{k−1} per planned axis, N (the sparse form needs it to recover Δτ_0).
    pub last_force_n: Vec<f64>,
    /// Upper triangle of P.
    pub p: CscMatrix<f64>,
    /// Linear cost q.
    pub q: Vec<f64>,
    /// Constraint matrix A.
    pub a: CscMatrix<f64>,
    /// Right-hand side b.
    pub b: Vec<f64>,
    /// Cones of the rows of A, in order.
    pub cones: Vec<SupportedConeT<f64>>,
}

/// The part of a QP solution the controller uses.
#[derive(Debug, Clone, PartialEq)]
pub struct QpPlan {
    /// Δτ_i, i < Nc, world vectors (unplanned axes zero), N.
    pub dtau_n: Vec<Vector3<f64>>,
    /// The slack ε, m/s.
    pub slack_mps: f64,
}

/// A CSC matrix, serializable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CscDump {
    /// Rows.
    pub nrows: usize,
    /// Columns.
    pub ncols: usize,
    /// Column pointers (ncols + 1).
    pub colptr: Vec<usize>,
    /// Row index of every stored entry.
    pub rowval: Vec<usize>,
    /// Value of every stored entry.
    pub nzval: Vec<f64>,
}

impl From<&CscMatrix<f64>> for CscDump {
    fn from(m: &CscMatrix<f64>) -> Self {
        Self {
            nrows: m.m,
            ncols: m.n,
            colptr: m.colptr.clone(),
            rowval: m.rowval.clone(),
            nzval: m.nzval.clone(),
        }
    }
}

/// One cone of a dump: `zero` (equalities) or `nonnegative` (Ax ≤ b) and its dimension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConeDump {
    /// `zero` or `nonnegative` (or clarabel's debug name for any other).
    pub kind: String,
    /// Rows it covers.
    pub dim: usize,
}

/// The solver settings a dump was solved with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SettingsDump {
    /// Iteration limit.
    pub max_iter: u32,
    /// Always false here.
    pub verbose: bool,
    /// Always false here (needed for data updates).
    pub presolve_enable: bool,
    /// clarabel's gap tolerance (absolute).
    pub tol_gap_abs: f64,
    /// clarabel's feasibility tolerance.
    pub tol_feas: f64,
}

/// One step's QP as clarabel saw it, and its outcome: serde_json serializable, for inspection
/// (`min ½xᵀPx + qᵀx, Ax + s = b, s ∈ cones`; P is the upper triangle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpDump {
    /// `condensed` or `sparse`.
    pub form: QpForm,
    /// Planned axes.
    pub dims: usize,
    /// Prediction horizon Np.
    pub np: usize,
    /// Control horizon Nc.
    pub nc: usize,
    /// VO half-planes (each Np rows, just before the last row ε ≥ 0).
    pub n_vo: usize,
    /// τ_{k−1} per planned axis, N.
    pub last_force_n: Vec<f64>,
    /// Upper triangle of P.
    pub p: CscDump,
    /// q.
    pub q: Vec<f64>,
    /// A.
    pub a: CscDump,
    /// b.
    pub b: Vec<f64>,
    /// Cones in row order.
    pub cones: Vec<ConeDump>,
    /// Settings.
    pub settings: SettingsDump,
    /// Primal solution x, when the solver ran.
    pub solution: Option<Vec<f64>>,
    /// clarabel's status (`Solved`, `MaxIterations`, …) or the setup error.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
}

impl Default for QpProblem {
    fn default() -> Self {
        Self {
            form: QpForm::Condensed,
            dims: 0,
            np: 0,
            nc: 0,
            n_vo: 0,
            last_force_n: Vec::new(),
            p: CscMatrix::zeros((0, 0)),
            q: Vec::new(),
            a: CscMatrix::zeros((0, 0)),
            b: Vec::new(),
            cones: Vec::new(),
        }
    }
}

/// Column-wise CSC builder over reused buffers.
struct CscBuilder<'a> {
    m: &'a mut CscMatrix<f64>,
}

impl<'a> CscBuilder<'a> {
    fn start(m: &'a mut CscMatrix<f64>, nrows: usize, ncols: usize) -> Self {
        m.m = nrows;
        m.n = ncols;
        m.colptr.clear();
        m.rowval.clear();
        m.nzval.clear();
        m.colptr.push(0);
        Self { m }
    }
    fn push(&mut self, row: usize, value: f64) {
        self.m.rowval.push(row);
        self.m.nzval.push(value);
    }
    fn end_column(&mut self) {
        self.m.colptr.push(self.m.rowval.len());
    }
    /// The slack column ε: −1 in each of the `n_vo × np` VO rows from `vo_row0` and in its own
    /// bound row `eps_row` (the same in both assemblies).
    fn slack_column(&mut self, vo_row0: usize, n_vo: usize, np: usize, eps_row: usize) {
        for h in 0..n_vo {
            for j in 0..np {
                self.push(vo_row0 + h * np + j, -1.0);
            }
        }
        self.push(eps_row, -1.0);
        self.end_column();
    }
}

impl QpProblem {
    /// Number of variables.
    pub fn n(&self) -> usize {
        self.q.len()
    }

    /// Number of constraint rows.
    pub fn m(&self) -> usize {
        self.b.len()
    }

    /// Index of ε in x.
    pub fn slack_index(&self) -> usize {
        self.q.len().saturating_sub(1)
    }

    /// Index of the first VO row in A.
    pub fn first_vo_row(&self) -> usize {
        self.m().saturating_sub(1 + self.n_vo * self.np)
    }

    /// True when every entry of P, q, A, b is finite.
    pub fn is_finite(&self) -> bool {
        self.p.nzval.iter().all(|v| v.is_finite())
            && self.q.iter().all(|v| v.is_finite())
            && self.a.nzval.iter().all(|v| v.is_finite())
            && self.b.iter().all(|v| v.is_finite())
    }

    /// Assemble the QP of `spec` in `form`, reusing this problem's buffers.
    pub fn assemble(&mut self, form: QpForm, spec: &QpSpec<'_>) {
        let pred = spec.prediction;
        self.dims = pred.dims();
        self.np = pred.np();
        self.nc = pred.nc();
        self.n_vo = spec.vo_rows.len();
        self.form = form.resolve(self.dims, self.np, self.nc, self.n_vo);
        self.last_force_n.clear();
        self.last_force_n
            .extend(pred.axes.iter().map(|ax| ax.initial.last_force_n));
        match self.form {
            QpForm::Condensed => self.assemble_condensed(spec),
            QpForm::Sparse | QpForm::Auto => self.assemble_sparse(spec),
        }
    }

    fn reference(spec: &QpSpec<'_>, a: usize, j: usize) -> (f64, f64) {
        // Pad a short reference with its last sample (a held goal).
        let p = spec
            .reference_position_m
            .get(j)
            .or(spec.reference_position_m.last())
            .map_or(0.0, |v| v[a]);
        let v = spec
            .reference_velocity_mps
            .get(j)
            .or(spec.reference_velocity_mps.last())
            .map_or(0.0, |v| v[a]);
        (p, v)
    }

    fn assemble_condensed(&mut self, spec: &QpSpec<'_>) {
        let pred = spec.prediction;
        let (dims, np, nc, n_vo) = (self.dims, self.np, self.nc, self.n_vo);
        let w = spec.weights;
        let bd = spec.bounds;
        let nu = dims * nc;
        let n = nu + 1;
        let r1 = nu;
        let r2 = 2 * nu;
        let r3 = 3 * nu;
        let r4 = 4 * nu;
        let r5 = r4 + n_vo * np;
        let m = r5 + 1;

        // P (upper) and q.
        self.q.clear();
        self.q.resize(n, 0.0);
        {
            let mut pb = CscBuilder::start(&mut self.p, n, n);
            for (a, ax) in pred.axes.iter().enumerate() {
                let (qp, qv, r) = (w.q_position_pm2[a], w.q_velocity_s2pm2[a], w.r_dtau_pn2[a]);
                for i in 0..nc {
                    for row in 0..=i {
                        // Θ rows below max(i, row) are zero (Θ[j][i] = 0 for j < i).
                        let mut h = 0.0;
                        for j in i..np {
                            h += qp * ax.theta_position[(j, row)] * ax.theta_position[(j, i)]
                                + qv * ax.theta_velocity[(j, row)] * ax.theta_velocity[(j, i)];
                        }
                        if row == i {
                            h += r;
                        }
                        pb.push(a * nc + row, 2.0 * h);
                    }
                    pb.end_column();
                }
                for j in 0..np {
                    let (pr, vr) = Self::reference(spec, a, j);
                    let ep = qp * (ax.free_position_m[j] - pr);
                    let ev = qv * (ax.free_velocity_mps[j] - vr);
                    for i in 0..nc.min(j + 1) {
                        self.q[a * nc + i] +=
                            2.0 * (ax.theta_position[(j, i)] * ep + ax.theta_velocity[(j, i)] * ev);
                    }
                }
            }
            pb.push(nu, 2.0 * w.slack_quadratic_s2pm2);
            pb.end_column();
        }
        self.q[nu] = w.slack_linear_spm;

        // A.
        {
            let mut ab = CscBuilder::start(&mut self.a, m, n);
            for (a, ax) in pred.axes.iter().enumerate() {
                for i in 0..nc {
                    ab.push(a * nc + i, 1.0);
                    ab.push(r1 + a * nc + i, -1.0);
                    for k in i..nc {
                        ab.push(r2 + a * nc + k, 1.0);
                    }
                    for k in i..nc {
                        ab.push(r3 + a * nc + k, -1.0);
                    }
                    for (h, row) in spec.vo_rows.iter().enumerate() {
                        for j in i..np {
                            ab.push(r4 + h * np + j, -row.normal[a] * ax.theta_velocity[(j, i)]);
                        }
                    }
                    ab.end_column();
                }
            }
            ab.slack_column(r4, n_vo, np, r5);
        }

        // b.
        self.b.clear();
        self.b.resize(m, 0.0);
        for (a, ax) in pred.axes.iter().enumerate() {
            let u = ax.initial.last_force_n;
            for i in 0..nc {
                self.b[a * nc + i] = bd.dtau_max_n[a];
                self.b[r1 + a * nc + i] = -bd.dtau_min_n[a];
                self.b[r2 + a * nc + i] = bd.tau_max_n[a] - u;
                self.b[r3 + a * nc + i] = u - bd.tau_min_n[a];
            }
        }
        for (h, row) in spec.vo_rows.iter().enumerate() {
            for j in 0..np {
                let nv: f64 = pred
                    .axes
                    .iter()
                    .enumerate()
                    .map(|(a, ax)| row.normal[a] * ax.free_velocity_mps[j])
                    .sum();
                self.b[r4 + h * np + j] = nv - row.bound_mps.get(j).copied().unwrap_or(0.0);
            }
        }
        self.b[r5] = 0.0;

        self.cones.clear();
        self.cones.push(SupportedConeT::NonnegativeConeT(m));
    }

    fn assemble_sparse(&mut self, spec: &QpSpec<'_>) {
        let pred = spec.prediction;
        let (dims, np, nc, n_vo) = (self.dims, self.np, self.nc, self.n_vo);
        let w = spec.weights;
        let bd = spec.bounds;
        let nb = 2 * np + nc;
        let n = dims * nb + 1;
        let eps = dims * nb;
        let e_rows = 2 * np * dims;
        let i0 = e_rows;
        let v0 = i0 + 4 * nc * dims;
        let r_eps = v0 + n_vo * np;
        let m = r_eps + 1;
        let pos_row = |a: usize, j: usize| a * 2 * np + (j - 1);
        let vel_row = |a: usize, j: usize| a * 2 * np + np + (j - 1);

        // P (upper) and q.
        self.q.clear();
        self.q.resize(n, 0.0);
        {
            let mut pb = CscBuilder::start(&mut self.p, n, n);
            for (a, ax) in pred.axes.iter().enumerate() {
                let base = a * nb;
                let (qp, qv, r) = (w.q_position_pm2[a], w.q_velocity_s2pm2[a], w.r_dtau_pn2[a]);
                for j in 1..=np {
                    pb.push(base + j - 1, 2.0 * qp);
                    pb.end_column();
                    self.q[base + j - 1] = -2.0 * qp * Self::reference(spec, a, j - 1).0;
                }
                for j in 1..=np {
                    pb.push(base + np + j - 1, 2.0 * qv);
                    pb.end_column();
                    self.q[base + np + j - 1] = -2.0 * qv * Self::reference(spec, a, j - 1).1;
                }
                for i in 0..nc {
                    let col = base + 2 * np + i;
                    if i > 0 {
                        pb.push(col - 1, -2.0 * r);
                    }
                    let terms = if i + 1 < nc { 2.0 } else { 1.0 };
                    pb.push(col, 2.0 * r * terms);
                    pb.end_column();
                }
                self.q[base + 2 * np] = -2.0 * r * ax.initial.last_force_n;
            }
            pb.push(eps, 2.0 * w.slack_quadratic_s2pm2);
            pb.end_column();
        }
        self.q[eps] = w.slack_linear_spm;

        // A.
        {
            let mut ab = CscBuilder::start(&mut self.a, m, n);
            for (a, ax) in pred.axes.iter().enumerate() {
                let md = &ax.model;
                let ib = i0 + a * 4 * nc;
                for j in 1..=np {
                    ab.push(pos_row(a, j), 1.0);
                    if j < np {
                        ab.push(pos_row(a, j + 1), -1.0);
                    }
                    ab.end_column();
                }
                for j in 1..=np {
                    if j < np {
                        ab.push(pos_row(a, j + 1), -md.period_s);
                    }
                    ab.push(vel_row(a, j), 1.0);
                    if j < np {
                        ab.push(vel_row(a, j + 1), -md.velocity_gain);
                    }
                    for (h, row) in spec.vo_rows.iter().enumerate() {
                        ab.push(v0 + h * np + (j - 1), -row.normal[a]);
                    }
                    ab.end_column();
                }
                for i in 0..nc {
                    // τ_i drives v_{i+1}; the last one is held to the end of the horizon.
                    if i + 1 < nc {
                        ab.push(vel_row(a, i + 1), -md.input_gain_mpsn);
                    } else {
                        for j in (i + 1)..=np {
                            ab.push(vel_row(a, j), -md.input_gain_mpsn);
                        }
                    }
                    ab.push(ib + i, 1.0);
                    if i + 1 < nc {
                        ab.push(ib + i + 1, -1.0);
                    }
                    ab.push(ib + nc + i, -1.0);
                    if i + 1 < nc {
                        ab.push(ib + nc + i + 1, 1.0);
                    }
                    ab.push(ib + 2 * nc + i, 1.0);
                    ab.push(ib + 3 * nc + i, -1.0);
                    ab.end_column();
                }
            }
            ab.slack_column(v0, n_vo, np, r_eps);
        }

        // b.
        self.b.clear();
        self.b.resize(m, 0.0);
        for (a, ax) in pred.axes.iter().enumerate() {
            let md = &ax.model;
            let s0 = ax.initial;
            let ib = i0 + a * 4 * nc;
            for j in 1..=np {
                self.b[pos_row(a, j)] = if j == 1 {
                    s0.position_m + md.period_s * s0.velocity_mps
                } else {
                    0.0
                };
                self.b[vel_row(a, j)] = if j == 1 {
                    md.velocity_gain * s0.velocity_mps + md.drift_mps
                } else {
                    md.drift_mps
                };
            }
            let u = s0.last_force_n;
            for i in 0..nc {
                let shift = if i == 0 { u } else { 0.0 };
                self.b[ib + i] = bd.dtau_max_n[a] + shift;
                self.b[ib + nc + i] = -bd.dtau_min_n[a] - shift;
                self.b[ib + 2 * nc + i] = bd.tau_max_n[a];
                self.b[ib + 3 * nc + i] = -bd.tau_min_n[a];
            }
        }
        for (h, row) in spec.vo_rows.iter().enumerate() {
            for j in 0..np {
                self.b[v0 + h * np + j] = -row.bound_mps.get(j).copied().unwrap_or(0.0);
            }
        }
        self.b[r_eps] = 0.0;

        self.cones.clear();
        self.cones.push(SupportedConeT::ZeroConeT(e_rows));
        self.cones
            .push(SupportedConeT::NonnegativeConeT(m - e_rows));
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

impl QpDump {
    /// The solution's Δτ_i per planned axis (`[axis][i]`), N, when there is a solution.
    pub fn dtau_n(&self) -> Option<Vec<Vec<f64>>> {
        let x = self.solution.as_ref()?;
        Some(decode_dtau(
            self.form,
            self.dims,
            self.np,
            self.nc,
            &self.last_force_n,
            x,
        ))
    }

    /// The solution's slack ε, m/s, when there is a solution.
    pub fn slack_mps(&self) -> Option<f64> {
        self.solution.as_ref()?.last().copied()
    }
}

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
        })
    }

    /// A dump of `qp` with this solver's settings and `outcome`.
    pub fn dump(&self, qp: &QpProblem, outcome: &Result<QpSolution, String>) -> QpDump {
        let settings = self.settings();
        let cones = qp
            .cones
            .iter()
            .map(|c| match c {
                SupportedConeT::ZeroConeT(d) => ConeDump {
                    kind: "zero".to_string(),
                    dim: *d,
                },
                SupportedConeT::NonnegativeConeT(d) => ConeDump {
                    kind: "nonnegative".to_string(),
                    dim: *d,
                },
                // The MPC builds no other cone; keep the name for completeness.
                other => ConeDump {
                    kind: format!("{other:?}"),
                    dim: 0,
                },
            })
            .collect();
        let (solution, status, iterations) = match outcome {
            Ok(s) => (Some(s.x.clone()), s.status.to_string(), s.iterations),
            Err(e) => (None, e.clone(), 0),
        };
        QpDump {
            form: qp.form,
            dims: qp.dims,
            np: qp.np,
            nc: qp.nc,
            n_vo: qp.n_vo,
            last_force_n: qp.last_force_n.clone(),
            p: CscDump::from(&qp.p),
            q: qp.q.clone(),
            a: CscDump::from(&qp.a),
            b: qp.b.clone(),
            cones,
            settings: SettingsDump {
                max_iter: settings.max_iter,
                verbose: settings.verbose,
                presolve_enable: settings.presolve_enable,
                tol_gap_abs: settings.tol_gap_abs,
                tol_feas: settings.tol_feas,
            },
            solution,
            status,
            iterations,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::model::ModelParams;
    use clarabel::algebra::TriangularMatrixChecks;

    fn params() -> ModelParams {
        ModelParams {
            mass_kg: [6.5; 3],
            linear_damping_nspm: [2.0, 2.0, 3.0],
            quadratic_damping_ns2pm2: [18.0, 18.0, 30.0],
        }
    }

    fn weights() -> QpWeights {
        QpWeights {
            q_position_pm2: [10.0, 7.0, 5.0],
            q_velocity_s2pm2: [1.0, 0.5, 0.0],
            r_dtau_pn2: [2.0, 1.0, 3.0],
            slack_quadratic_s2pm2: 1e4,
            slack_linear_spm: 1e3,
        }
    }

    fn bounds() -> QpBounds {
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
            &params(),
            dims,
            &Vector3::new(0.1, -0.2, -0.5),
            &Vector3::new(0.05, -0.02, 0.01),
            &Vector3::new(0.2, -0.4, 0.1),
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

    /// The objective ½xᵀPx + qᵀx with P given by its upper triangle.
    fn objective(qp: &QpProblem, x: &[f64]) -> f64 {
        let mut v = 0.0;
        for c in 0..qp.p.n {
            for k in qp.p.colptr[c]..qp.p.colptr[c + 1] {
                let r = qp.p.rowval[k];
                let term = qp.p.nzval[k] * x[r] * x[c];
                v += if r == c { 0.5 * term } else { term };
            }
        }
        v + qp.q.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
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
    fn both_forms_agree_and_respect_bounds() {
        for (dims, np, nc) in [(2, 20, 10), (3, 12, 12), (2, 8, 3)] {
            let (pred, rp, rv) = setup(dims, np, nc);
            let vo = vec![VoRow {
                normal: Vector3::new(0.6, -0.8, 0.0),
                bound_mps: vec![0.03; np],
            }];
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
                let mut solver = QpSolver::new(SolverOptions::default());
                let sol = solver.solve(&qp).unwrap();
                assert!(sol.is_usable(), "{form:?}: {:?}", sol.status);
                assert!(objective(&qp, &sol.x).is_finite());
                let plan = qp.plan(&sol.x);
                let mut tau = last;
                for d in &plan.dtau_n {
                    tau += d;
                    for a in 0..dims {
                        assert!(d[a] >= b.dtau_min_n[a] - 1e-6 && d[a] <= b.dtau_max_n[a] + 1e-6);
                        assert!(tau[a] >= b.tau_min_n[a] - 1e-6 && tau[a] <= b.tau_max_n[a] + 1e-6);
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
        assert!(!back.settings.verbose && !back.settings.presolve_enable);
    }
}
