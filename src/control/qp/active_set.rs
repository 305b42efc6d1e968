//! A dense dual active-set solver (Goldfarb & Idnani 1983) for the condensed QP, an exact
//! alternative to clarabel's interior point for the small dense problems a crowd poses.
//!
//! Why: a robot in a 100-robot crowd poses the condensed QP with 11 variables (Δτ over Nc = 5
//! on two axes, and ε) and ~200 rows, of which a handful bind. clarabel's interior point pays
//! a factorisation of every row at every one of its ~20 iterations (~500 µs); the dual method
//! starts at the unconstrained minimiser and adds the most violated row at a time, so its work
//! is one pass over the rows per active-set change (a few µs). It solves the same strictly
//! convex problem to machine precision: its answer is the QP's unique optimum, which clarabel
//! approaches to its tolerance. (The one Rust port of Goldfarb–Idnani, the `quadprog` crate,
//! is GPL-2.0, which this crate's licence cannot take: hence this file.)
//!
//! The method, for min ½xᵀPx + qᵀx s.t. Ax ≤ b (P positive definite): keep J with JᵀN = [R; 0]
//! for the active rows' inward normals N (columns −a_i), R upper triangular, J = L⁻ᵀQ (L the
//! Cholesky factor of P). From the unconstrained minimiser, repeatedly take the most violated
//! row p (by distance, a_pᵀx − b_p over |a_p|), and step along the primal direction
//! z = J₂J₂ᵀn_p (which keeps the active rows active) and the dual direction r = R⁻¹J₁ᵀn_p,
//! stopping at the full step that makes p active (then add it) or at the partial step where an
//! active row's multiplier reaches zero (then drop that row and go on with p). Each change is a
//! few Givens rotations of J and R. Every step raises the dual objective, so no active set
//! repeats: the method ends after finitely many changes (here bounded by `max_iter`).

use nalgebra::{DMatrix, DVector};

use super::rows::Rows;
use super::QpProblem;

/// How a dual active-set solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActiveSetStatus {
    /// Every row holds to the tolerance at the optimum.
    Solved,
    /// A violated row cannot be made to hold: the rows are inconsistent.
    Infeasible,
    /// The active set changed `max_iter` times without ending.
    MaxIterations,
    /// P is not positive definite (the method needs it strictly convex).
    NotPositiveDefinite,
}

/// A dual active-set solve of a QP.
#[derive(Debug, Clone, PartialEq)]
pub struct ActiveSetSolution {
    /// How it ended.
    pub status: ActiveSetStatus,
    /// The optimum when `Solved` (else the last iterate, or empty).
    pub x: Vec<f64>,
    /// Active-set changes (rows added or dropped).
    pub iterations: u32,
    /// The rows active at the end, in the order they were added.
    pub active_rows: Vec<usize>,
}

/// Relative feasibility tolerance: a row with a_iᵀx − b_i ≤ this × (1 + |b_i|) holds.
const FEASIBILITY_TOL: f64 = 1e-9;
/// A row whose normal has less than this fraction of its length outside the active rows'
/// span is linearly dependent on them (no primal step can make it active).
const DEPENDENCE_TOL: f64 = 1e-12;

impl QpProblem {
    /// Solve this problem with the dual active-set method (see the module doc), when it is
    /// condensed with every row Ax ≤ b; `None` for any other problem. It reads the rows by
    /// their structure (`rows`), so it needs no CSC matrix A ([`QpProblem::assemble_rows_only`]).
    pub fn solve_dual_active_set(
        &self,
        max_iter: u32,
        hint: &[usize],
    ) -> Option<ActiveSetSolution> {
        let n = self.q.len();
        let m = self.b.len();
        if !self.is_condensed_inequalities()
            || self.p.n != n
            || self.p.m != n
            || self.rows.shape() != (m, n)
        {
            return None;
        }
        Some(solve(
            self.dense_p(),
            &DVector::from_column_slice(&self.q),
            &self.rows,
            &DVector::from_column_slice(&self.b),
            max_iter,
            hint,
        ))
    }
}

/// min ½xᵀPx + qᵀx s.t. Ax ≤ b by the Goldfarb–Idnani dual method (see the module doc).
///
/// `hint`: rows to add first, in order, while they are violated (say the previous step's
/// active rows). The method may add any violated row at each change and still ends at the
/// unique optimum, so a hint changes only how many changes it takes.
pub fn dual_active_set(
    p: DMatrix<f64>,
    q: &DVector<f64>,
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    max_iter: u32,
    hint: &[usize],
) -> ActiveSetSolution {
    solve(p, q, a, b, max_iter, hint)
}

/// [`dual_active_set`] over any [`Rows`] of A.
fn solve<R: Rows>(
    p: DMatrix<f64>,
    q: &DVector<f64>,
    a: &R,
    b: &DVector<f64>,
    max_iter: u32,
    hint: &[usize],
) -> ActiveSetSolution {
    let n = q.len();
    let m = b.len();
    let ended = |status, x: &DVector<f64>, iterations, active: &[usize]| ActiveSetSolution {
        status,
        x: x.iter().copied().collect(),
        iterations,
        active_rows: active.to_vec(),
    };
    if a.shape() != (m, n) {
        return ended(ActiveSetStatus::Infeasible, &DVector::zeros(0), 0, &[]);
    }
    let Some(chol) = p.cholesky() else {
        return ended(
            ActiveSetStatus::NotPositiveDefinite,
            &DVector::zeros(0),
            0,
            &[],
        );
    };
    // J = L⁻ᵀ, so that JJᵀ = P⁻¹; x starts at the unconstrained minimiser −P⁻¹q.
    let Some(l_inv) = chol.l().solve_lower_triangular(&DMatrix::identity(n, n)) else {
        return ended(
            ActiveSetStatus::NotPositiveDefinite,
            &DVector::zeros(0),
            0,
            &[],
        );
    };
    let mut j = l_inv.transpose();
    let mut x = -chol.solve(q);
    let mut r = DMatrix::<f64>::zeros(n, n);
    let mut active: Vec<usize> = Vec::with_capacity(n);
    let mut u: Vec<f64> = Vec::with_capacity(n);
    let mut is_active = vec![false; m];
    // |a_i|, computed when row i is first found violated (NaN until then).
    let mut row_norm = vec![f64::NAN; m];
    let mut iterations = 0u32;
    let mut ax = DVector::<f64>::zeros(m);
    let mut scratch = Vec::new();
    let mut normal = DVector::<f64>::zeros(n);
    let mut d = DVector::<f64>::zeros(n);
    let mut z = DVector::<f64>::zeros(n);
    let mut dual_dir: Vec<f64> = Vec::with_capacity(n);
    loop {
        // (x, active set) => the first violated hinted row, else the most violated row p, or
        // the optimum.
        let violates = |i: usize, a_i_x: f64| {
            !is_active[i] && a_i_x - b[i] > FEASIBILITY_TOL * (1.0 + b[i].abs())
        };
        // The hinted rows are tested one by one: the product with every row is formed only
        // once they all hold (a good hint then costs one product, not one per change).
        let mut hinted = None;
        for &i in hint {
            if i < m && !is_active[i] {
                a.row_into(i, &mut normal);
                if violates(i, normal.dot(&x)) {
                    hinted = Some(i);
                    break;
                }
            }
        }
        let row = match hinted {
            Some(i) => i,
            None => {
                a.apply(&x, &mut ax, &mut scratch);
                let mut worst: Option<(usize, f64)> = None;
                for i in 0..m {
                    if !violates(i, ax[i]) {
                        continue;
                    }
                    if row_norm[i].is_nan() {
                        a.row_into(i, &mut normal);
                        row_norm[i] = normal.norm();
                    }
                    if row_norm[i] == 0.0 {
                        // 0 ≤ b_i fails: nothing can satisfy this row.
                        return ended(ActiveSetStatus::Infeasible, &x, iterations, &active);
                    }
                    let distance = (ax[i] - b[i]) / row_norm[i];
                    if worst.is_none_or(|(_, w)| distance > w) {
                        worst = Some((i, distance));
                    }
                }
                match worst {
                    Some((i, _)) => i,
                    None => return ended(ActiveSetStatus::Solved, &x, iterations, &active),
                }
            }
        };
        // The row as n_pᵀx ≥ b_p with n_p = −a_p, b_p = −b.
        a.row_into(row, &mut normal);
        normal.neg_mut();
        let bound = -b[row];
        let mut u_new = 0.0;
        loop {
            iterations += 1;
            if iterations > max_iter {
                return ended(ActiveSetStatus::MaxIterations, &x, iterations, &active);
            }
            let k = active.len();
            // (J, R, n_p) => primal direction z, dual direction r.
            j.tr_mul_to(&normal, &mut d);
            if k < n {
                z.gemv(1.0, &j.columns(k, n - k), &d.rows(k, n - k), 0.0);
            } else {
                z.fill(0.0);
            }
            back_substitute(&r, &d, k, &mut dual_dir);
            // The partial step: the first active multiplier to reach zero.
            let mut partial: Option<(usize, f64)> = None;
            for (i, (&ui, &ri)) in u.iter().zip(&dual_dir).enumerate() {
                if ri > 0.0 {
                    // A multiplier rounded below zero steps by nothing, not backwards.
                    let t = (ui / ri).max(0.0);
                    if partial.is_none_or(|(_, tp)| t < tp) {
                        partial = Some((i, t));
                    }
                }
            }
            // The full step: the one that makes row p hold with equality.
            let independent = d.rows(k, n - k).norm() > DEPENDENCE_TOL * d.norm();
            let full = independent.then(|| (bound - normal.dot(&x)) / z.dot(&normal));
            let t = match (full, partial) {
                (None, None) => {
                    return ended(ActiveSetStatus::Infeasible, &x, iterations, &active);
                }
                (Some(tf), Some((_, tp))) => tf.min(tp),
                (Some(tf), None) => tf,
                (None, Some((_, tp))) => tp,
            };
            if full.is_some() {
                x.axpy(t, &z, 1.0);
            }
            for (ui, ri) in u.iter_mut().zip(&dual_dir) {
                *ui -= t * ri;
            }
            u_new += t;
            match (full, partial) {
                (Some(tf), partial) if partial.is_none_or(|(_, tp)| tf <= tp) => {
                    add_row(&mut j, &mut r, &mut d, k);
                    active.push(row);
                    u.push(u_new);
                    is_active[row] = true;
                    break;
                }
                (_, Some((drop, _))) => {
                    drop_row(&mut j, &mut r, drop, k);
                    is_active[active.remove(drop)] = false;
                    u.remove(drop);
                }
                // Unreachable: a full step not taken means a shorter partial one.
                (_, None) => {
                    return ended(ActiveSetStatus::Infeasible, &x, iterations, &active);
                }
            }
        }
    }
}

/// out = R[..k, ..k]⁻¹ d[..k] for the upper-triangular R.
fn back_substitute(r: &DMatrix<f64>, d: &DVector<f64>, k: usize, out: &mut Vec<f64>) {
    out.clear();
    out.resize(k, 0.0);
    for i in (0..k).rev() {
        let mut s = d[i];
        for c in i + 1..k {
            s -= r[(i, c)] * out[c];
        }
        out[i] = s / r[(i, i)];
    }
}

/// Givens rotation (c, s) taking (x, y) to (√(x²+y²), 0).
fn givens(x: f64, y: f64) -> Option<(f64, f64, f64)> {
    let h = x.hypot(y);
    (h > 0.0).then(|| (x / h, y / h, h))
}

/// Rotate columns `c0`, `c1` of J by (c, s): J ← J Gᵀ, so JᵀN's rows c0, c1 turn by G.
fn rotate_columns(j: &mut DMatrix<f64>, c0: usize, c1: usize, c: f64, s: f64) {
    for i in 0..j.nrows() {
        let (x, y) = (j[(i, c0)], j[(i, c1)]);
        j[(i, c0)] = c * x + s * y;
        j[(i, c1)] = -s * x + c * y;
    }
}

/// Make d = Jᵀn_p zero below row k by rotations of J's trailing columns, and append it to R as
/// column k.
fn add_row(j: &mut DMatrix<f64>, r: &mut DMatrix<f64>, d: &mut DVector<f64>, k: usize) {
    let n = d.len();
    for i in (k + 1..n).rev() {
        if let Some((c, s, h)) = givens(d[i - 1], d[i]) {
            d[i - 1] = h;
            d[i] = 0.0;
            rotate_columns(j, i - 1, i, c, s);
        }
    }
    for i in 0..=k {
        r[(i, k)] = d[i];
    }
}

/// Remove active row `drop` of `k`: shift R's later columns left and restore its triangle by
/// rotations, turning J's columns alike.
fn drop_row(j: &mut DMatrix<f64>, r: &mut DMatrix<f64>, drop: usize, k: usize) {
    for c in drop..k - 1 {
        for i in 0..=c + 1 {
            r[(i, c)] = r[(i, c + 1)];
        }
    }
    for i in 0..k {
        r[(i, k - 1)] = 0.0;
    }
    for c in drop..k - 1 {
        let Some((cs, sn, h)) = givens(r[(c, c)], r[(c + 1, c)]) else {
            continue;
        };
        r[(c, c)] = h;
        r[(c + 1, c)] = 0.0;
        for col in c + 1..k - 1 {
            let (x, y) = (r[(c, col)], r[(c + 1, col)]);
            r[(c, col)] = cs * x + sn * y;
            r[(c + 1, col)] = -sn * x + cs * y;
        }
        rotate_columns(j, c, c + 1, cs, sn);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (no dependency on the seed streams).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// The KKT conditions of min ½xᵀPx + qᵀx s.t. Ax ≤ b at a solution: feasible, and
    /// Px + q = −Σ u_i a_i over the active rows with u ≥ 0 (the multipliers recovered by least
    /// squares).
    fn assert_kkt(
        p: &DMatrix<f64>,
        q: &DVector<f64>,
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        s: &ActiveSetSolution,
    ) {
        assert_eq!(s.status, ActiveSetStatus::Solved);
        let x = DVector::from_column_slice(&s.x);
        let ax = a * &x;
        for i in 0..b.len() {
            assert!(
                ax[i] <= b[i] + 1e-7 * (1.0 + b[i].abs()),
                "row {i}: {} > {}",
                ax[i],
                b[i]
            );
        }
        let grad = p * &x + q;
        if s.active_rows.is_empty() {
            assert!(grad.norm() < 1e-8 * (1.0 + q.norm()), "{grad}");
            return;
        }
        let na = DMatrix::from_columns(
            &s.active_rows
                .iter()
                .map(|&i| a.row(i).transpose())
                .collect::<Vec<_>>(),
        );
        let u = na.clone().svd(true, true).solve(&(-&grad), 1e-12).unwrap();
        assert!((&na * &u + &grad).norm() < 1e-7 * (1.0 + grad.norm()));
        for (k, ui) in u.iter().enumerate() {
            assert!(*ui >= -1e-8 * (1.0 + u.norm()), "multiplier {k} = {ui}");
            // Active rows hold with equality.
            let i = s.active_rows[k];
            assert!((ax[i] - b[i]).abs() < 1e-7 * (1.0 + b[i].abs()));
        }
    }

    #[test]
    fn random_strictly_convex_qps_meet_their_kkt_conditions() {
        let mut state = 7u64;
        for case in 0..200 {
            let n = 2 + case % 10;
            let m = 1 + (case * 7) % 40;
            let g = DMatrix::from_fn(n, n, |_, _| lcg(&mut state));
            let p = &g * g.transpose() + DMatrix::identity(n, n) * 0.1;
            let q = DVector::from_fn(n, |_, _| 3.0 * lcg(&mut state));
            let a = DMatrix::from_fn(m, n, |_, _| lcg(&mut state));
            // b > 0 keeps x = 0 feasible.
            let b = DVector::from_fn(m, |_, _| 0.05 + lcg(&mut state).abs());
            let s = dual_active_set(p.clone(), &q, &a, &b, 1000, &[]);
            assert_kkt(&p, &q, &a, &b, &s);
            // Any hint (here every third row, and some out of range) ends at the same optimum.
            let hint: Vec<usize> = (0..m + 3).rev().step_by(3).collect();
            let h = dual_active_set(p.clone(), &q, &a, &b, 1000, &hint);
            assert_kkt(&p, &q, &a, &b, &h);
            for (x, y) in s.x.iter().zip(&h.x) {
                assert!(
                    (x - y).abs() < 1e-7 * (1.0 + x.abs()),
                    "case {case}: {x} vs {y}"
                );
            }
        }
    }

    /// The condensed MPC problem with several cones at once, against clarabel.
    #[test]
    fn mpc_problems_with_many_cones_match_clarabel() {
        use super::super::{QpBounds, QpForm, QpSolver, QpSpec, QpWeights, SolverOptions, VoRow};
        use crate::control::model::{ModelParams, Prediction};
        use nalgebra::Vector3;
        let mut state = 11u64;
        let (np, nc) = (20, 5);
        for case in 0..40 {
            let pred = Prediction::new(
                &ModelParams::default_controller(),
                2,
                &Vector3::new(0.0, 0.0, -1.0),
                &Vector3::new(0.1 * lcg(&mut state), 0.1 * lcg(&mut state), 0.0),
                &Vector3::new(0.3 * lcg(&mut state), 0.3 * lcg(&mut state), 0.0),
                &Vector3::zeros(),
                0.1,
                np,
                nc,
            );
            let rp: Vec<_> = (1..=np)
                .map(|j| Vector3::new(0.02 * j as f64, 0.01 * j as f64 * lcg(&mut state), -1.0))
                .collect();
            let rv = vec![Vector3::new(0.1, 0.0, 0.0); np];
            let w = QpWeights {
                q_position_pm2: [10.0; 3],
                q_velocity_s2pm2: [15.0; 3],
                r_dtau_pn2: [1.0; 3],
                slack_quadratic_s2pm2: if case % 2 == 0 { 1e4 } else { 1e6 },
                slack_linear_spm: if case % 2 == 0 { 1e3 } else { 1e5 },
            };
            let b = QpBounds {
                dtau_min_n: [-0.3; 3],
                dtau_max_n: [0.3; 3],
                tau_min_n: [-1.0; 3],
                tau_max_n: [1.0; 3],
            };
            // 0..12 cones of random normals, some binding, some not, some past reach (slack).
            let vo: Vec<VoRow> = (0..case % 13)
                .map(|_| {
                    let th = std::f64::consts::PI * lcg(&mut state);
                    VoRow {
                        normal: Vector3::new(th.cos(), th.sin(), 0.0),
                        bound_mps: vec![0.15 * lcg(&mut state); np],
                        incremental: false,
                        steps: (0..np).collect(),
                        slack_weight: 1.0,
                    }
                })
                .collect();
            let mut qp = QpProblem::default();
            qp.assemble(
                QpForm::Condensed,
                &QpSpec {
                    prediction: &pred,
                    reference_position_m: &rp,
                    reference_velocity_mps: &rv,
                    weights: &w,
                    bounds: &b,
                    vo_rows: &vo,
                },
            );
            let s = qp.solve_dual_active_set(500, &[]).expect("condensed");
            assert_eq!(s.status, ActiveSetStatus::Solved, "case {case}");
            let c = QpSolver::new(SolverOptions::default()).solve(&qp).unwrap();
            assert!(c.is_usable());
            // The exact optimum costs no more than clarabel's answer, which is within its gap
            // tolerance (1e-6 relative: with the 1e5 slack price Δτ may differ by ~1e-3 N).
            let (os, oc) = (qp.objective(&s.x), qp.objective(&c.x));
            assert!(
                os <= oc + 1e-9 * (1.0 + oc.abs()),
                "case {case}: {os} > {oc}"
            );
            assert!(
                oc - os <= 2e-6 * (1.0 + oc.abs()),
                "case {case}: {os} ≪ {oc}"
            );
            let eps_s = s.x[qp.slack_index()];
            let eps_c = c.x[qp.slack_index()];
            assert!(
                (eps_s - eps_c).abs() < 1e-6,
                "case {case}: ε {eps_s} vs {eps_c}"
            );
            // Every row holds at the active-set solution.
            let mut ax = vec![0.0; qp.b.len()];
            for col in 0..qp.a.n {
                for k in qp.a.colptr[col]..qp.a.colptr[col + 1] {
                    ax[qp.a.rowval[k]] += qp.a.nzval[k] * s.x[col];
                }
            }
            for (l, r) in ax.iter().zip(&qp.b) {
                assert!(*l <= r + 1e-8 * (1.0 + r.abs()));
            }
        }
    }

    #[test]
    fn a_box_clips_the_unconstrained_minimiser() {
        // min ½|x|² − (3, −0.5)·x on −1 ≤ x ≤ 1: x = (1, −0.5), the upper x₀ bound active.
        let p = DMatrix::identity(2, 2);
        let q = DVector::from_column_slice(&[-3.0, 0.5]);
        let a = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]);
        let b = DVector::from_column_slice(&[1.0; 4]);
        let s = dual_active_set(p, &q, &a, &b, 100, &[]);
        assert_eq!(s.status, ActiveSetStatus::Solved);
        assert!((s.x[0] - 1.0).abs() < 1e-12 && (s.x[1] + 0.5).abs() < 1e-12);
        assert_eq!(s.active_rows, vec![0]);
    }

    #[test]
    fn inconsistent_rows_are_infeasible_and_an_indefinite_p_is_refused() {
        // x ≤ −1 and −x ≤ −1 (x ≥ 1).
        let p = DMatrix::identity(1, 1);
        let q = DVector::zeros(1);
        let a = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
        let b = DVector::from_column_slice(&[-1.0, -1.0]);
        let s = dual_active_set(p, &q, &a, &b, 100, &[]);
        assert_eq!(s.status, ActiveSetStatus::Infeasible);
        let s = dual_active_set(-DMatrix::identity(1, 1), &q, &a, &b, 100, &[]);
        assert_eq!(s.status, ActiveSetStatus::NotPositiveDefinite);
    }
}
