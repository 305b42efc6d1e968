//! Assembly of the MPC's QP into clarabel's form, in both formulations: condensed (variables
//! Δτ and ε, dense per axis) and sparse (positions, velocities and forces tied by the model as
//! equality rows). Buffers are reused between steps.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

use super::{QpForm, QpProblem, QpSpec};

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
    /// The slack column ε: −w in each row of each VO half-plane (`rows`: each half-plane's
    /// row count and [`super::VoRow::slack_weight`] w), from `vo_row0`, and −1 in its own bound row `eps_row`
    /// (the same in both assemblies).
    fn slack_column(
        &mut self,
        vo_row0: usize,
        rows: impl Iterator<Item = (usize, f64)>,
        eps_row: usize,
    ) {
        let mut r = vo_row0;
        for (count, slack_weight) in rows {
            for _ in 0..count {
                self.push(r, -slack_weight);
                r += 1;
            }
        }
        self.push(eps_row, -1.0);
        self.end_column();
    }
}

impl QpProblem {
    /// Assemble the QP of `spec` in `form`, reusing this problem's buffers.
    pub fn assemble(&mut self, form: QpForm, spec: &QpSpec<'_>) {
        self.assemble_with(form, spec, true);
    }

    /// [`Self::assemble`] in the condensed form, leaving the CSC matrix A to be written from the
    /// rows' structure only when a caller needs it ([`Self::ensure_a`]): the dual active-set
    /// method reads the structure.
    pub(crate) fn assemble_rows_only(&mut self, spec: &QpSpec<'_>) {
        self.assemble_with(QpForm::Condensed, spec, false);
    }

    fn assemble_with(&mut self, form: QpForm, spec: &QpSpec<'_>, write_a: bool) {
        let pred = spec.prediction;
        self.a_stale = false;
        self.dims = pred.dims();
        self.np = pred.np();
        self.nc = pred.nc();
        self.n_vo = spec.vo_rows.len();
        self.vo_rows = spec.vo_rows.iter().map(|r| r.steps.len()).sum();
        self.form = form.resolve(self.dims, self.nc, self.vo_rows);
        self.last_force_n.clear();
        self.last_force_n
            .extend(pred.axes.iter().map(|ax| ax.initial.last_force_n));
        match self.form {
            QpForm::Condensed => self.assemble_condensed(spec, write_a),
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

    fn assemble_condensed(&mut self, spec: &QpSpec<'_>, write_a: bool) {
        let pred = spec.prediction;
        let (dims, np, nc, vo_rows) = (self.dims, self.np, self.nc, self.vo_rows);
        let w = spec.weights;
        let bd = spec.bounds;
        let nu = dims * nc;
        let n = nu + 1;
        let r1 = nu;
        let r2 = 2 * nu;
        let r3 = 3 * nu;
        let r4 = 4 * nu;
        let r5 = r4 + vo_rows;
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

        // A: its structure, and the CSC matrix unless the caller solves from the structure.
        self.rows.fill(
            nc,
            np,
            pred.axes.iter().map(|ax| &ax.theta_velocity),
            spec.vo_rows,
        );
        if write_a {
            self.write_condensed_a();
        } else {
            self.a_stale = true;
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
        let mut r = r4;
        for row in spec.vo_rows {
            for (s, &j) in row.steps.iter().enumerate() {
                let before = s.checked_sub(1).map(|p| row.steps[p]);
                let nv: f64 = pred
                    .axes
                    .iter()
                    .enumerate()
                    .map(|(a, ax)| {
                        let prev = match before {
                            Some(jp) if row.incremental => ax.free_velocity_mps[jp],
                            _ => 0.0,
                        };
                        row.normal[a] * (ax.free_velocity_mps[j] - prev)
                    })
                    .sum();
                self.b[r + s] = nv - row.bound_mps.get(j).copied().unwrap_or(0.0);
            }
            r += row.steps.len();
        }
        self.b[r5] = 0.0;

        self.cones.clear();
        self.cones.push(SupportedConeT::NonnegativeConeT(m));
    }

    /// Write the CSC matrix A of a condensed problem from its rows' structure, when
    /// [`Self::assemble_rows_only`] left it out (else nothing to do).
    pub fn ensure_a(&mut self) {
        if self.a_stale {
            self.write_condensed_a();
        }
    }

    /// False while A lags the rows' structure ([`Self::assemble_rows_only`]).
    pub fn a_is_written(&self) -> bool {
        !self.a_stale
    }

    fn write_condensed_a(&mut self) {
        let (dims, nc) = (self.dims, self.nc);
        let nu = dims * nc;
        let (m, n) = self.rows.shape();
        let r4 = 4 * nu;
        let mut ab = CscBuilder::start(&mut self.a, m, n);
        for a in 0..dims {
            for i in 0..nc {
                self.rows
                    .write_csc_columns(a, i, r4, |row, v| ab.push(row, v));
                ab.end_column();
            }
        }
        ab.slack_column(r4, self.rows.slack_weights(), m - 1);
        self.a_stale = false;
    }

    fn assemble_sparse(&mut self, spec: &QpSpec<'_>) {
        let pred = spec.prediction;
        let (dims, np, nc, vo_rows) = (self.dims, self.np, self.nc, self.vo_rows);
        let w = spec.weights;
        let bd = spec.bounds;
        let nb = 2 * np + nc;
        let n = dims * nb + 1;
        let eps = dims * nb;
        let e_rows = 2 * np * dims;
        let i0 = e_rows;
        let v0 = i0 + 4 * nc * dims;
        let r_eps = v0 + vo_rows;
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
                    let mut r = v0;
                    for row in spec.vo_rows {
                        if let Ok(s) = row.steps.binary_search(&(j - 1)) {
                            ab.push(r + s, -row.normal[a]);
                            // v_j is the previous velocity of the next posed incremental row
                            // (eq 28).
                            if row.incremental && s + 1 < row.steps.len() {
                                ab.push(r + s + 1, row.normal[a]);
                            }
                        }
                        r += row.steps.len();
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
            ab.slack_column(
                v0,
                spec.vo_rows.iter().map(|r| (r.steps.len(), r.slack_weight)),
                r_eps,
            );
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
        let mut r = v0;
        for row in spec.vo_rows {
            for (s, &j) in row.steps.iter().enumerate() {
                self.b[r + s] = -row.bound_mps.get(j).copied().unwrap_or(0.0);
            }
            r += row.steps.len();
        }
        self.b[r_eps] = 0.0;

        self.cones.clear();
        self.cones.push(SupportedConeT::ZeroConeT(e_rows));
        self.cones
            .push(SupportedConeT::NonnegativeConeT(m - e_rows));
    }
}
