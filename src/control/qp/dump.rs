//! The JSON dump of one step's QP ([`QpDump`], `--dump-qp`): P, A in CSC, q, b, cones, the
//! solver settings, the solution and the status, so the QP can be re-solved with any solver.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, SupportedConeT};
use serde::{Deserialize, Serialize};

use super::{decode_dtau, QpForm, QpProblem, QpSolution, QpSolver};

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

/// Every setting of clarabel's [`DefaultSettings`] a dump was solved with, as clarabel names
/// them (`max_iter`, `tol_gap_abs`, `tol_gap_rel`, `iterative_refinement_enable`, …), so that
/// a re-solve with clarabel uses exactly shoal's settings: deserialize them as clarabel's
/// `DefaultSettings` (a setting clarabel adds later is written too). `time_limit` is `null`
/// when there is none (JSON has no infinity).
#[derive(Debug, Clone)]
pub struct SettingsDump(pub DefaultSettings<f64>);

impl SettingsDump {
    /// The settings as a JSON object (`time_limit` null when infinite).
    fn to_json(&self) -> serde_json::Value {
        // serde_json writes a non-finite number as null.
        serde_json::to_value(&self.0).unwrap_or(serde_json::Value::Null)
    }
}

impl PartialEq for SettingsDump {
    fn eq(&self, other: &Self) -> bool {
        self.to_json() == other.to_json()
    }
}

impl Serialize for SettingsDump {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.to_json().serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SettingsDump {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut value = serde_json::Value::deserialize(deserializer)?;
        // A null (an infinite time limit) is clarabel's default, which an absent field gets.
        if let Some(map) = value.as_object_mut() {
            map.retain(|_, v| !v.is_null());
        }
        serde_json::from_value(value)
            .map(SettingsDump)
            .map_err(serde::de::Error::custom)
    }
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
    /// VO half-planes (their rows lie just before the last row ε ≥ 0).
    pub n_vo: usize,
    /// Their rows in all (n_vo · Np unless `controller.vo_row_stride` thins them).
    #[serde(default)]
    pub vo_rows: usize,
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
    /// True when the exact unconstrained optimum answered and clarabel was not called
    /// (`controller.qp_unconstrained_first`; status `Solved`, 0 iterations): a re-solve with
    /// clarabel reaches the same x to its tolerance.
    #[serde(default)]
    pub unconstrained: bool,
    /// True when the dual active-set method solved it and clarabel was not called
    /// (`controller.qp_solver = "dual-active-set"`; `iterations` counts its active-set
    /// changes).
    #[serde(default)]
    pub active_set: bool,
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

impl QpSolver {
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
        let (solution, status, iterations, unconstrained, active_set) = match outcome {
            Ok(s) => (
                Some(s.x.clone()),
                s.status.to_string(),
                s.iterations,
                s.unconstrained,
                s.active_set,
            ),
            Err(e) => (None, e.clone(), 0, false, false),
        };
        QpDump {
            form: qp.form,
            dims: qp.dims,
            np: qp.np,
            nc: qp.nc,
            n_vo: qp.n_vo,
            vo_rows: qp.vo_rows,
            last_force_n: qp.last_force_n.clone(),
            p: CscDump::from(&qp.p),
            q: qp.q.clone(),
            a: CscDump::from(&qp.a),
            b: qp.b.clone(),
            cones,
            settings: SettingsDump(settings),
            solution,
            status,
            iterations,
            unconstrained,
            active_set,
        }
    }
}
