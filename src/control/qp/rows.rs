//! The condensed QP's inequality rows Ax ≤ b kept by their structure rather than as a matrix:
//! the Δτ and τ bounds (identity and running-sum rows), the VO half-planes over the horizon
//! (eq 30–32 through Θ_v) and ε ≥ 0.
//!
//! Why: in a crowd a robot's condensed QP has ~300 VO rows on 11 variables. The dual active-set
//! method evaluates Ax once per active-set change; as a dense product that is m·n multiplies
//! (and building A, in CSC and then dense, cost as much as the solve). By the structure it is
//! the predicted velocity changes Θ_v Δτ per axis and step (dims · Np · Nc), then a dot with
//! the normal per VO row: about a third of the work, and nothing to build. The CSC matrix
//! clarabel and the QP dump read is written from this same structure
//! ([`CondensedRows::write_csc_columns`]), so both describe one problem.

use nalgebra::{DMatrix, DVector};

use super::VoRow;

/// A VO half-plane's rows in the condensed layout.
#[derive(Debug, Clone, PartialEq)]
struct Plane {
    normal: [f64; 3],
    incremental: bool,
    slack_weight: f64,
    /// Its posed steps are `CondensedRows::steps[first..first + len]`.
    first: usize,
    len: usize,
}

/// The rows of a condensed QP (variables Δτ per axis over Nc, then ε), in the order of
/// [`super::QpProblem`]'s condensed assembly: Δτ ≤ max, −Δτ ≤ −min, Σ Δτ ≤ τ_max − τ_{k−1},
/// −Σ Δτ ≤ τ_{k−1} − τ_min (per axis and step, 4·dims·Nc rows), the VO rows (one per posed
/// step of each half-plane), and −ε ≤ 0.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CondensedRows {
    dims: usize,
    nc: usize,
    np: usize,
    /// Θ_v per planned axis (Np × Nc; zero above the diagonal).
    theta_velocity: Vec<DMatrix<f64>>,
    planes: Vec<Plane>,
    steps: Vec<usize>,
    /// (half-plane, index of its step) of each VO row.
    vo_row: Vec<(usize, usize)>,
}

impl CondensedRows {
    /// The structure for `dims` axes of Θ_v (`theta_velocity`) and the half-planes `vo`.
    pub(super) fn fill<'a>(
        &mut self,
        nc: usize,
        np: usize,
        theta_velocity: impl ExactSizeIterator<Item = &'a DMatrix<f64>>,
        vo: &[VoRow],
    ) {
        self.dims = theta_velocity.len();
        self.nc = nc;
        self.np = np;
        self.theta_velocity.truncate(self.dims);
        for (a, t) in theta_velocity.enumerate() {
            match self.theta_velocity.get_mut(a) {
                Some(mine) => mine.clone_from(t),
                None => self.theta_velocity.push(t.clone()),
            }
        }
        self.planes.clear();
        self.steps.clear();
        self.vo_row.clear();
        for (p, row) in vo.iter().enumerate() {
            self.planes.push(Plane {
                normal: [row.normal[0], row.normal[1], row.normal[2]],
                incremental: row.incremental,
                slack_weight: row.slack_weight,
                first: self.steps.len(),
                len: row.steps.len(),
            });
            self.steps.extend_from_slice(&row.steps);
            self.vo_row.extend((0..row.steps.len()).map(|s| (p, s)));
        }
    }

    fn nu(&self) -> usize {
        self.dims * self.nc
    }

    /// Rows and columns of A.
    pub fn shape(&self) -> (usize, usize) {
        (4 * self.nu() + self.vo_row.len() + 1, self.nu() + 1)
    }

    /// A's entry of VO row (`plane`, `s`) in column (axis `a`, step `i`), or `None` where the
    /// row does not reach that column (i past the row's step). Incremental rows subtract the
    /// previous posed step's velocity (eq 28).
    fn vo_entry(&self, plane: &Plane, s: usize, a: usize, i: usize) -> Option<f64> {
        let j = self.steps[plane.first + s];
        if j < i {
            return None;
        }
        let theta = &self.theta_velocity[a];
        let prev = match s.checked_sub(1).map(|p| self.steps[plane.first + p]) {
            Some(jp) if plane.incremental && jp >= i => theta[(jp, i)],
            _ => 0.0,
        };
        Some(-plane.normal[a] * (theta[(j, i)] - prev))
    }

    /// The entries of Δτ column (axis `a`, step `i`) as (row, value), in row order, for the
    /// CSC matrix: the bound rows, then the VO rows from `vo_row0`.
    pub(super) fn write_csc_columns(
        &self,
        a: usize,
        i: usize,
        vo_row0: usize,
        mut push: impl FnMut(usize, f64),
    ) {
        let (nu, nc) = (self.nu(), self.nc);
        push(a * nc + i, 1.0);
        push(nu + a * nc + i, -1.0);
        for k in i..nc {
            push(2 * nu + a * nc + k, 1.0);
        }
        for k in i..nc {
            push(3 * nu + a * nc + k, -1.0);
        }
        let mut r = vo_row0;
        for plane in &self.planes {
            for s in 0..plane.len {
                if let Some(v) = self.vo_entry(plane, s, a, i) {
                    push(r + s, v);
                }
            }
            r += plane.len;
        }
    }

    /// Each half-plane's row count and slack weight, in order.
    pub(super) fn slack_weights(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.planes.iter().map(|p| (p.len, p.slack_weight))
    }

    /// out = A x. `dv` is scratch (the predicted velocity changes, dims · Np).
    pub fn apply(&self, x: &[f64], out: &mut [f64], dv: &mut Vec<f64>) {
        let (nu, nc, np) = (self.nu(), self.nc, self.np);
        let eps = x[nu];
        for a in 0..self.dims {
            let mut sum = 0.0;
            for k in 0..nc {
                let c = a * nc + k;
                let v = x[c];
                sum += v;
                out[c] = v;
                out[nu + c] = -v;
                out[2 * nu + c] = sum;
                out[3 * nu + c] = -sum;
            }
        }
        dv.clear();
        for (a, theta) in self.theta_velocity.iter().enumerate() {
            for j in 0..np {
                let mut s = 0.0;
                for i in 0..nc.min(j + 1) {
                    s += theta[(j, i)] * x[a * nc + i];
                }
                dv.push(s);
            }
        }
        let (vo_out, eps_out) = out[4 * nu..].split_at_mut(self.vo_row.len());
        let mut rows = vo_out.iter_mut();
        for plane in &self.planes {
            let steps = &self.steps[plane.first..plane.first + plane.len];
            let given = plane.slack_weight * eps;
            for ((s, &j), out_r) in steps.iter().enumerate().zip(rows.by_ref()) {
                let mut v = 0.0;
                for (a, dv_a) in dv.chunks_exact(np).enumerate() {
                    let prev = match s.checked_sub(1) {
                        Some(p) if plane.incremental => dv_a[steps[p]],
                        _ => 0.0,
                    };
                    v -= plane.normal[a] * (dv_a[j] - prev);
                }
                *out_r = v - given;
            }
        }
        eps_out[0] = -eps;
    }

    /// Row `row` of A into `out` (length n).
    pub fn row_into(&self, row: usize, out: &mut [f64]) {
        let (nu, nc) = (self.nu(), self.nc);
        out.fill(0.0);
        match row {
            r if r < nu => out[r] = 1.0,
            r if r < 2 * nu => out[r - nu] = -1.0,
            r if r < 4 * nu => {
                let (sign, c) = if r < 3 * nu {
                    (1.0, r - 2 * nu)
                } else {
                    (-1.0, r - 3 * nu)
                };
                let (a, k) = (c / nc, c % nc);
                for v in &mut out[a * nc..=a * nc + k] {
                    *v = sign;
                }
            }
            r => match self.vo_row.get(r - 4 * nu) {
                Some(&(p, s)) => {
                    let plane = &self.planes[p];
                    for a in 0..self.dims {
                        for i in 0..nc {
                            if let Some(v) = self.vo_entry(plane, s, a, i) {
                                out[a * nc + i] = v;
                            }
                        }
                    }
                    out[nu] = -plane.slack_weight;
                }
                None => out[nu] = -1.0,
            },
        }
    }

    /// True when every entry of the structure is finite.
    pub fn is_finite(&self) -> bool {
        self.theta_velocity
            .iter()
            .all(|t| t.iter().all(|v| v.is_finite()))
            && self
                .planes
                .iter()
                .all(|p| p.normal.iter().all(|v| v.is_finite()) && p.slack_weight.is_finite())
    }
}

/// The rows the dual active-set method reads: A x, and one row at a time.
pub(super) trait Rows {
    /// Rows and columns.
    fn shape(&self) -> (usize, usize);
    /// out = A x (`scratch` for the implementation's use).
    fn apply(&self, x: &DVector<f64>, out: &mut DVector<f64>, scratch: &mut Vec<f64>);
    /// Row `row` into `out`.
    fn row_into(&self, row: usize, out: &mut DVector<f64>);
}

impl Rows for DMatrix<f64> {
    fn shape(&self) -> (usize, usize) {
        self.shape()
    }
    fn apply(&self, x: &DVector<f64>, out: &mut DVector<f64>, _: &mut Vec<f64>) {
        out.gemv(1.0, self, x, 0.0);
    }
    fn row_into(&self, row: usize, out: &mut DVector<f64>) {
        out.copy_from(&self.row(row).transpose());
    }
}

impl Rows for CondensedRows {
    fn shape(&self) -> (usize, usize) {
        CondensedRows::shape(self)
    }
    fn apply(&self, x: &DVector<f64>, out: &mut DVector<f64>, scratch: &mut Vec<f64>) {
        CondensedRows::apply(self, x.as_slice(), out.as_mut_slice(), scratch);
    }
    fn row_into(&self, row: usize, out: &mut DVector<f64>) {
        CondensedRows::row_into(self, row, out.as_mut_slice());
    }
}

#[cfg(test)]
mod tests {
    use super::super::{vo_steps, QpForm, QpProblem, QpSpec, VoRow};
    use crate::control::model::{ModelParams, Prediction};
    use nalgebra::{DMatrix, DVector, Vector3};

    /// A condensed problem with four half-planes (two of them obstacles' at half the slack).
    fn problem(incremental: bool, stride: usize, rows_only: bool) -> QpProblem {
        let (np, nc) = (20, 5);
        let pred = Prediction::new(
            &ModelParams::default_controller(),
            2,
            &Vector3::new(0.0, 0.0, -1.0),
            &Vector3::new(0.05, -0.02, 0.0),
            &Vector3::new(0.1, 0.2, 0.0),
            &Vector3::zeros(),
            0.1,
            np,
            nc,
        );
        let rp: Vec<_> = (1..=np)
            .map(|j| Vector3::new(0.02 * j as f64, -0.01 * j as f64, -1.0))
            .collect();
        let rv = vec![Vector3::new(0.1, 0.0, 0.0); np];
        let (w, b) = (
            super::super::tests::weights(),
            super::super::tests::bounds(),
        );
        let vo: Vec<VoRow> = (0..4)
            .map(|k| {
                let th = 0.7 * k as f64 + 0.3;
                VoRow {
                    normal: Vector3::new(th.cos(), th.sin(), 0.0),
                    bound_mps: (0..np).map(|j| 0.05 - 0.002 * j as f64).collect(),
                    incremental,
                    steps: vo_steps(np, nc, stride),
                    slack_weight: if k % 2 == 0 { 1.0 } else { 0.5 },
                }
            })
            .collect();
        let spec = QpSpec {
            prediction: &pred,
            reference_position_m: &rp,
            reference_velocity_mps: &rv,
            weights: &w,
            bounds: &b,
            vo_rows: &vo,
        };
        let mut qp = QpProblem::default();
        if rows_only {
            qp.assemble_rows_only(&spec);
        } else {
            qp.assemble(QpForm::Condensed, &spec);
        }
        qp
    }

    #[test]
    fn the_rows_read_as_the_csc_matrix_written_from_them() {
        for (incremental, stride) in [(false, 1), (true, 1), (false, 4), (true, 3)] {
            let qp = problem(incremental, stride, false);
            let (m, n) = qp.rows.shape();
            assert_eq!((m, n), (qp.a.m, qp.a.n));
            assert_eq!(m, qp.b.len());
            let mut dense = DMatrix::<f64>::zeros(m, n);
            for c in 0..n {
                for k in qp.a.colptr[c]..qp.a.colptr[c + 1] {
                    dense[(qp.a.rowval[k], c)] += qp.a.nzval[k];
                }
            }
            let x: Vec<f64> = (0..n).map(|i| ((i * 7 % 5) as f64 - 2.0) * 0.1).collect();
            let mut ax = vec![0.0; m];
            qp.rows.apply(&x, &mut ax, &mut Vec::new());
            let want = &dense * DVector::from_column_slice(&x);
            let mut row = vec![0.0; n];
            for i in 0..m {
                assert!(
                    (ax[i] - want[i]).abs() <= 1e-12 * (1.0 + want[i].abs()),
                    "row {i} ({incremental}, {stride}): {} vs {}",
                    ax[i],
                    want[i]
                );
                qp.rows.row_into(i, &mut row);
                for (c, v) in row.iter().enumerate() {
                    assert_eq!(*v, dense[(i, c)], "row {i} column {c}");
                }
            }
        }
    }

    #[test]
    fn a_problem_assembled_without_a_writes_the_same_a_when_asked() {
        for (incremental, stride) in [(false, 1), (true, 3)] {
            let full = problem(incremental, stride, false);
            let mut lazy = problem(incremental, stride, true);
            assert!(full.a_is_written() && !lazy.a_is_written());
            assert!(lazy.is_finite());
            // The active-set method needs no A: the same answer either way.
            let s = lazy.solve_dual_active_set(1000, &[]).expect("condensed");
            let t = full.solve_dual_active_set(1000, &[]).expect("condensed");
            assert_eq!(s, t);
            lazy.ensure_a();
            assert!(lazy.a_is_written());
            assert_eq!(lazy.a.colptr, full.a.colptr);
            assert_eq!(lazy.a.rowval, full.a.rowval);
            assert_eq!(lazy.a.nzval, full.a.nzval);
            assert_eq!((lazy.a.m, lazy.a.n), (full.a.m, full.a.n));
            assert_eq!(lazy.b, full.b);
            assert_eq!(lazy.q, full.q);
        }
    }
}
