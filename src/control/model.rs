//! The MPC prediction model (eq 9–12) and its condensed form over the horizon (eq 15, 26).
//!
//! Per world axis the model is m v̇ = τ − D_l v − D_nl |v| v (eq 9 with diagonal M, D; the
//! axes are decoupled, so every matrix here is per axis). The damping is linearised about the
//! current velocity v₀ *with* its affine term (the paper's eq 12 keeps only the Jacobian
//! −D_l − 2 D_nl |v₀|, which at v₀ ≠ 0 predicts twice the quadratic drag; the affine term
//! D_nl |v₀| v₀ makes the model exact at v₀):
//!
//! v̇ ≈ (τ − (D_l + 2 D_nl |v₀|) v + D_nl |v₀| v₀) / m,
//!
//! Euler-discretised with the control period T and augmented with the last input (eq 10–11):
//! ξ = (p, v, τ_{k−1}), ξ_{k+1} = A ξ_k + B Δτ_k + w with
//! A = [[1, T, 0], [0, 1 + T a, T/m], [0, 0, 1]], B = [0, T/m, 1]ᵀ, w = [0, T c, 0]ᵀ.
//!
//! Over Np steps with Nc inputs (Δτ_i = 0 for i ≥ Nc, so τ is held after Nc) the predicted
//! positions and velocities are Y = Ψ ξ₀ + Γ + Θ ΔU (eq 15, 26; Γ collects the affine drift).

use nalgebra::{DMatrix, Matrix3, Vector3};

/// The controller's own model of one robot, per world axis (SPEC §6: not the plant's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelParams {
    /// Mass per axis, kg.
    pub mass_kg: [f64; 3],
    /// Linear damping D_l per axis, N s/m.
    pub linear_damping_nspm: [f64; 3],
    /// Quadratic damping D_nl per axis, N s²/m².
    pub quadratic_damping_ns2pm2: [f64; 3],
}

impl ModelParams {
    /// The model a controller block asks for (`model_mass_kg`, `model_*_damping_*`).
    pub fn of(config: &crate::scenario::ControllerConfig) -> Self {
        Self {
            mass_kg: config.model_mass_kg,
            linear_damping_nspm: config.model_linear_damping_nspm,
            quadratic_damping_ns2pm2: config.model_quadratic_damping_ns2pm2,
        }
    }

    /// The default controller's model (6.5 kg, D_l 2/2/3, D_nl 18/18/30): the tests' plant.
    #[cfg(test)]
    pub(crate) fn default_controller() -> Self {
        Self::of(&crate::scenario::ControllerConfig::default())
    }
}

/// The augmented state ξ of one axis (eq 10).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisState {
    /// Position, m.
    pub position_m: f64,
    /// Velocity, m/s.
    pub velocity_mps: f64,
    /// The input of the previous step τ_{k−1}, N.
    pub last_force_n: f64,
}

/// One axis of eq 9, linearised about v₀ and Euler-discretised (eq 11–12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisModel {
    /// Control period T, s.
    pub period_s: f64,
    /// v_{k+1} = velocity_gain v_k + input_gain τ_k + drift: 1 − T (D_l + 2 D_nl |v₀|)/m.
    pub velocity_gain: f64,
    /// T/m, m/(s N).
    pub input_gain_mpsn: f64,
    /// T D_nl |v₀| v₀ / m, m/s.
    pub drift_mps: f64,
}

impl AxisModel {
    /// Linearise m v̇ = τ − D_l v − D_nl |v| v about `v0_mps` and discretise with `period_s`.
    pub fn linearised(
        mass_kg: f64,
        linear_damping_nspm: f64,
        quadratic_damping_ns2pm2: f64,
        v0_mps: f64,
        period_s: f64,
    ) -> Self {
        let slope = (linear_damping_nspm + 2.0 * quadratic_damping_ns2pm2 * v0_mps.abs()) / mass_kg;
        Self {
            period_s,
            velocity_gain: 1.0 - period_s * slope,
            input_gain_mpsn: period_s / mass_kg,
            drift_mps: period_s * quadratic_damping_ns2pm2 * v0_mps.abs() * v0_mps / mass_kg,
        }
    }

    /// This model with a constant disturbance force `disturbance_n` (N) acting on the robot:
    /// m v̇ = τ + d − … adds T d / m to the drift (offset-free tracking, [`super::observer`]).
    pub fn with_disturbance(mut self, disturbance_n: f64, mass_kg: f64) -> Self {
        self.drift_mps += self.period_s * disturbance_n / mass_kg;
        self
    }

    /// The augmented A of eq 11.
    pub fn a_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            1.0,
            self.period_s,
            0.0,
            0.0,
            self.velocity_gain,
            self.input_gain_mpsn,
            0.0,
            0.0,
            1.0,
        )
    }

    /// The augmented B of eq 11.
    pub fn b_vector(&self) -> Vector3<f64> {
        Vector3::new(0.0, self.input_gain_mpsn, 1.0)
    }

    /// The affine drift w of the linearisation.
    pub fn w_vector(&self) -> Vector3<f64> {
        Vector3::new(0.0, self.drift_mps, 0.0)
    }

    /// One step of the augmented model (eq 10): τ_k = τ_{k−1} + Δτ_k, then Euler.
    pub fn step(&self, s: AxisState, dtau_n: f64) -> AxisState {
        let tau = s.last_force_n + dtau_n;
        AxisState {
            position_m: s.position_m + self.period_s * s.velocity_mps,
            velocity_mps: self.velocity_gain * s.velocity_mps
                + self.input_gain_mpsn * tau
                + self.drift_mps,
            last_force_n: tau,
        }
    }
}

/// The condensed prediction of one axis over Np steps with Nc inputs (eq 15, 26).
///
/// Row j − 1 of every matrix is predicted step k + j, j = 1..=Np.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisPrediction {
    /// The discretised model.
    pub model: AxisModel,
    /// ξ₀, the state at the current step.
    pub initial: AxisState,
    /// Ψ rows for the positions, Np × 3.
    pub psi_position: DMatrix<f64>,
    /// Ψ rows for the velocities, Np × 3.
    pub psi_velocity: DMatrix<f64>,
    /// Γ for the positions (the drift's contribution), m.
    pub affine_position_m: Vec<f64>,
    /// Γ for the velocities, m/s.
    pub affine_velocity_mps: Vec<f64>,
    /// Θ for the positions, Np × Nc, m/N.
    pub theta_position: DMatrix<f64>,
    /// Θ for the velocities, Np × Nc, m/(s N).
    pub theta_velocity: DMatrix<f64>,
    /// The free response Ψ ξ₀ + Γ (ΔU = 0), positions, m.
    pub free_position_m: Vec<f64>,
    /// The free response, velocities, m/s.
    pub free_velocity_mps: Vec<f64>,
}

impl AxisPrediction {
    /// Condense `model` from `initial` over `np` steps with `nc` inputs.
    pub fn new(model: AxisModel, initial: AxisState, np: usize, nc: usize) -> Self {
        let nc = nc.min(np);
        let a = model.a_matrix();
        let b = model.b_vector();
        let w = model.w_vector();
        let x0 = Vector3::new(
            initial.position_m,
            initial.velocity_mps,
            initial.last_force_n,
        );
        let mut psi_position = DMatrix::zeros(np, 3);
        let mut psi_velocity = DMatrix::zeros(np, 3);
        let mut affine_position_m = vec![0.0; np];
        let mut affine_velocity_mps = vec![0.0; np];
        let mut free_position_m = vec![0.0; np];
        let mut free_velocity_mps = vec![0.0; np];
        // impulse[m] = A^m B: the effect on ξ_{i+1+m} of a unit Δτ_i.
        let mut impulse = Vec::with_capacity(np);
        let mut a_pow = Matrix3::identity();
        let mut affine = Vector3::zeros();
        let mut g = b;
        for j in 0..np {
            // Γ_{j+1} = A Γ_j + w, A^{j+1} = A A^j.
            affine = a * affine + w;
            a_pow = a * a_pow;
            for c in 0..3 {
                psi_position[(j, c)] = a_pow[(0, c)];
                psi_velocity[(j, c)] = a_pow[(1, c)];
            }
            affine_position_m[j] = affine[0];
            affine_velocity_mps[j] = affine[1];
            let free = a_pow * x0 + affine;
            free_position_m[j] = free[0];
            free_velocity_mps[j] = free[1];
            impulse.push(g);
            g = a * g;
        }
        let mut theta_position = DMatrix::zeros(np, nc);
        let mut theta_velocity = DMatrix::zeros(np, nc);
        for j in 0..np {
            // Step k + j + 1 feels Δτ_i for i ≤ j through A^{j−i} B.
            for i in 0..nc.min(j + 1) {
                let h = impulse[j - i];
                theta_position[(j, i)] = h[0];
                theta_velocity[(j, i)] = h[1];
            }
        }
        Self {
            model,
            initial,
            psi_position,
            psi_velocity,
            affine_position_m,
            affine_velocity_mps,
            theta_position,
            theta_velocity,
            free_position_m,
            free_velocity_mps,
        }
    }

    /// Prediction horizon Np.
    pub fn np(&self) -> usize {
        self.free_position_m.len()
    }

    /// Control horizon Nc.
    pub fn nc(&self) -> usize {
        self.theta_position.ncols()
    }

    /// Predicted positions (m) and velocities (m/s) at k+1..=k+Np for increments `dtau_n`
    /// (Nc values; missing ones are zero) through the condensed form.
    pub fn predict(&self, dtau_n: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let np = self.np();
        let mut pos = self.free_position_m.clone();
        let mut vel = self.free_velocity_mps.clone();
        for (i, du) in dtau_n.iter().take(self.nc()).enumerate() {
            for j in i..np {
                pos[j] += self.theta_position[(j, i)] * du;
                vel[j] += self.theta_velocity[(j, i)] * du;
            }
        }
        (pos, vel)
    }

    /// Step-by-step simulation of the same linear model (the reference for [`Self::predict`]).
    pub fn simulate(&self, dtau_n: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut s = self.initial;
        let mut pos = Vec::with_capacity(self.np());
        let mut vel = Vec::with_capacity(self.np());
        for i in 0..self.np() {
            let du = if i < self.nc() {
                dtau_n.get(i).copied().unwrap_or(0.0)
            } else {
                0.0
            };
            s = self.model.step(s, du);
            pos.push(s.position_m);
            vel.push(s.velocity_mps);
        }
        (pos, vel)
    }

    /// The lowest and highest velocity (m/s) reachable at each predicted step within the Δτ
    /// and τ bounds (N): the force ramped down or up as fast as allowed, then held.
    ///
    /// v_{k+j} is increasing in every τ_i (its coefficients T/m · gain^n are ≥ 0 while the
    /// Euler model is stable), so the pointwise extreme τ sequence is extreme at every j.
    pub fn reachable_velocity(
        &self,
        dtau_min_n: f64,
        dtau_max_n: f64,
        tau_min_n: f64,
        tau_max_n: f64,
    ) -> (Vec<f64>, Vec<f64>) {
        let ramp = |up: bool| {
            let mut s = self.initial;
            let mut out = Vec::with_capacity(self.np());
            for i in 0..self.np() {
                let du = if i < self.nc() {
                    let tau = s.last_force_n;
                    if up {
                        (tau_max_n - tau).min(dtau_max_n).max(0.0)
                    } else {
                        (tau_min_n - tau).max(dtau_min_n).min(0.0)
                    }
                } else {
                    0.0
                };
                s = self.model.step(s, du);
                out.push(s.velocity_mps);
            }
            out
        };
        (ramp(false), ramp(true))
    }
}

/// The prediction of every planned axis of one robot (x, y; or x, y, z in 3-D).
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// One condensed prediction per planned axis, in axis order.
    pub axes: Vec<AxisPrediction>,
}

impl Prediction {
    /// Linearise `params` about `velocity_mps` and condense over `np`/`nc` for the first
    /// `dims` world axes (2: x, y; 3: x, y, z), from the current state and last force, with a
    /// constant disturbance force `disturbance_n` on the robot (zero: the paper's model).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        params: &ModelParams,
        dims: usize,
        position_m: &Vector3<f64>,
        velocity_mps: &Vector3<f64>,
        last_force_n: &Vector3<f64>,
        disturbance_n: &Vector3<f64>,
        period_s: f64,
        np: usize,
        nc: usize,
    ) -> Self {
        let axes = (0..dims.min(3))
            .map(|a| {
                let model = AxisModel::linearised(
                    params.mass_kg[a],
                    params.linear_damping_nspm[a],
                    params.quadratic_damping_ns2pm2[a],
                    velocity_mps[a],
                    period_s,
                )
                .with_disturbance(disturbance_n[a], params.mass_kg[a]);
                let initial = AxisState {
                    position_m: position_m[a],
                    velocity_mps: velocity_mps[a],
                    last_force_n: last_force_n[a],
                };
                AxisPrediction::new(model, initial, np, nc)
            })
            .collect();
        Self { axes }
    }

    /// Number of planned axes.
    pub fn dims(&self) -> usize {
        self.axes.len()
    }

    /// Prediction horizon Np.
    pub fn np(&self) -> usize {
        self.axes.first().map_or(0, AxisPrediction::np)
    }

    /// Control horizon Nc.
    pub fn nc(&self) -> usize {
        self.axes.first().map_or(0, AxisPrediction::nc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(v0: f64) -> AxisModel {
        AxisModel::linearised(6.5, 2.0, 18.0, v0, 0.1)
    }

    #[test]
    fn linearisation_is_exact_at_v0() {
        for v0 in [-0.3, 0.0, 0.05, 0.2] {
            let m = model(v0);
            let tau = 0.7;
            let s = AxisState {
                position_m: 0.0,
                velocity_mps: v0,
                last_force_n: tau,
            };
            let next = m.step(s, 0.0);
            let exact = v0 + 0.1 * (tau - 2.0 * v0 - 18.0 * v0.abs() * v0) / 6.5;
            assert!((next.velocity_mps - exact).abs() < 1e-14);
            assert!((next.position_m - 0.1 * v0).abs() < 1e-14);
        }
    }

    #[test]
    fn theta_is_lower_triangular_and_positive() {
        let p = AxisPrediction::new(
            model(0.1),
            AxisState {
                position_m: 1.0,
                velocity_mps: 0.1,
                last_force_n: 0.2,
            },
            20,
            10,
        );
        for j in 0..20 {
            for i in 0..10 {
                if i > j {
                    assert_eq!(p.theta_velocity[(j, i)], 0.0);
                } else {
                    assert!(p.theta_velocity[(j, i)] > 0.0);
                }
                // A Δτ reaches the position one step after the velocity (explicit Euler).
                if i >= j {
                    assert_eq!(p.theta_position[(j, i)], 0.0);
                }
            }
        }
    }

    #[test]
    fn reachable_bounds_the_greedy_ramps() {
        let p = AxisPrediction::new(
            model(0.0),
            AxisState {
                position_m: 0.0,
                velocity_mps: 0.0,
                last_force_n: 1.4,
            },
            20,
            10,
        );
        let (lo, hi) = p.reachable_velocity(-0.3, 0.3, -1.5, 1.5);
        // Up: 1.4 → 1.5 then held; down: 1.1, 0.8, …, −1.3, then −1.5 (a last step of −0.2).
        let (_, v_hi) = p.simulate(&[0.1]);
        let mut down = [-0.3; 10];
        down[9] = -0.2;
        let (_, v_lo) = p.simulate(&down);
        for j in 0..20 {
            assert!((hi[j] - v_hi[j]).abs() < 1e-12);
            assert!((lo[j] - v_lo[j]).abs() < 1e-12);
        }
    }
}
