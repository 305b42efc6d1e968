//! The exact shortcut tried before clarabel: the condensed cost's minimiser with ε = 0 and no
//! inequality row, kept when it satisfies every row.
//!
//! Why it is exact: the condensed cost separates into J(ΔU) + Λε² + λε with Λ > 0, λ ≥ 0.
//! Let ΔU* minimise J (P's ΔU block is positive definite: R > 0). If (ΔU*, 0) satisfies every
//! row, it is feasible, and any feasible (ΔU, ε ≥ 0) costs J(ΔU) + Λε² + λε ≥ J(ΔU*) + 0: so
//! (ΔU*, 0) is the QP's optimum (unique, P being positive definite), the one clarabel would
//! approach to its tolerance. A robot cruising in open water, unsaturated and outside every
//! cone, needs no interior-point solve (in a 100-robot crossing about half of the QPs).

use nalgebra::{DMatrix, DVector};

use super::QpProblem;

impl QpProblem {
    /// The optimum of this condensed problem when the minimiser of its cost with ε = 0 and no
    /// inequality row satisfies every row (see the module doc); `None` when it violates one,
    /// or the problem is not condensed, not of the MPC's layout, or P's ΔU block is not
    /// positive definite.
    pub fn unconstrained_optimum(&self) -> Option<Vec<f64>> {
        let x = self.unconstrained_optimum_x()?;
        // Every row is Ax ≤ b (one nonnegative cone, as `unconstrained_optimum_x` checks).
        let mut ax = vec![0.0; self.b.len()];
        for (c, xc) in x.iter().enumerate() {
            for k in self.a.colptr[c]..self.a.colptr[c + 1] {
                ax[self.a.rowval[k]] += self.a.nzval[k] * xc;
            }
        }
        ax.iter().zip(&self.b).all(|(l, r)| l <= r).then_some(x)
    }

    /// The minimiser of this condensed problem's cost with ε = 0 and no inequality row, feasible
    /// or not; `None` as for [`Self::unconstrained_optimum`].
    fn unconstrained_optimum_x(&self) -> Option<Vec<f64>> {
        if !self.is_condensed_inequalities() {
            return None;
        }
        let n = self.q.len();
        let nu = n.checked_sub(1)?;
        if nu != self.dims * self.nc
            || self.p.n != n
            || self.a.n != n
            || self.a.m != self.b.len()
            || self.b.len() != 4 * nu + self.vo_rows + 1
            || self.q[nu] < 0.0
        {
            return None;
        }
        // P's ΔU block, dense and symmetric, from the upper triangle; ε must be uncoupled.
        let mut h = DMatrix::<f64>::zeros(nu, nu);
        for c in 0..n {
            for k in self.p.colptr[c]..self.p.colptr[c + 1] {
                let (r, v) = (self.p.rowval[k], self.p.nzval[k]);
                match (r < nu, c < nu) {
                    (true, true) => {
                        h[(r, c)] = v;
                        h[(c, r)] = v;
                    }
                    (false, false) if v > 0.0 => {}
                    _ => return None,
                }
            }
        }
        let rhs = DVector::from_iterator(nu, self.q[..nu].iter().map(|v| -v));
        let du = h.cholesky()?.solve(&rhs);
        let mut x: Vec<f64> = du.iter().copied().collect();
        x.push(0.0);
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{QpBounds, QpForm, QpSolver, QpSpec, QpWeights, SolverOptions, VoRow};
    use super::*;
    use crate::control::model::{ModelParams, Prediction};
    use nalgebra::Vector3;

    fn problem(tau_max_n: f64, vo: &[VoRow]) -> QpProblem {
        let (np, nc) = (20, 5);
        let pred = Prediction::new(
            &ModelParams::default_controller(),
            2,
            &Vector3::new(0.0, 0.0, -1.0),
            &Vector3::new(0.05, 0.0, 0.0),
            &Vector3::new(0.1, 0.0, 0.0),
            &Vector3::zeros(),
            0.1,
            np,
            nc,
        );
        let rp: Vec<_> = (1..=np)
            .map(|j| Vector3::new(0.005 * j as f64, 0.01, -1.0))
            .collect();
        let rv = vec![Vector3::new(0.05, 0.0, 0.0); np];
        let w = QpWeights {
            q_position_pm2: [10.0; 3],
            q_velocity_s2pm2: [15.0; 3],
            r_dtau_pn2: [1.0; 3],
            slack_quadratic_s2pm2: 1e4,
            slack_linear_spm: 1e3,
        };
        let b = QpBounds {
            dtau_min_n: [-0.3; 3],
            dtau_max_n: [0.3; 3],
            tau_min_n: [-tau_max_n; 3],
            tau_max_n: [tau_max_n; 3],
        };
        let mut qp = QpProblem::default();
        qp.assemble(
            QpForm::Condensed,
            &QpSpec {
                prediction: &pred,
                reference_position_m: &rp,
                reference_velocity_mps: &rv,
                weights: &w,
                bounds: &b,
                vo_rows: vo,
            },
        );
        qp
    }

    fn clarabel(qp: &QpProblem) -> Vec<f64> {
        let sol = QpSolver::new(SolverOptions::default()).solve(qp).unwrap();
        assert!(sol.is_usable());
        sol.x
    }

    fn row(bound_mps: f64) -> VoRow {
        VoRow {
            normal: Vector3::new(-1.0, 0.0, 0.0),
            bound_mps: vec![bound_mps; 20],
            incremental: false,
            steps: (0..20).collect(),
            slack_weight: 1.0,
        }
    }

    #[test]
    fn an_unconstrained_optimum_is_clarabels() {
        // Loose bounds and a half-plane far from the plan: no row binds.
        let qp = problem(1.5, &[row(-1.0)]);
        let x = qp.unconstrained_optimum().expect("no row binds");
        let y = clarabel(&qp);
        assert_eq!(x.len(), y.len());
        for (a, b) in x.iter().zip(&y) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        assert_eq!(x[x.len() - 1], 0.0);
    }

    #[test]
    fn a_binding_row_sends_the_qp_to_clarabel() {
        // τ bound at 0.12 N under the 0.1 N held force, the plan wanting more.
        assert!(problem(0.12, &[]).unconstrained_optimum_x().is_some());
        assert!(problem(0.12, &[]).unconstrained_optimum().is_none());
        // A half-plane asking v_x ≤ 0 (the plan moves forward at 0.05 m/s).
        assert!(problem(1.5, &[row(0.0)]).unconstrained_optimum().is_none());
        // Not condensed: no shortcut.
        let mut sparse = problem(1.5, &[]);
        sparse.form = QpForm::Sparse;
        assert!(sparse.unconstrained_optimum().is_none());
    }
}
