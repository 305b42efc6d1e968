//! Offset-free tracking: the MPC family's estimate of its robot's state and of the steady force
//! the water (and every unmodelled effect) exerts on it.
//!
//! The prediction model (eq 9–12) knows no current: under a steady current the MPC settles where
//! its model's force balance says, off the reference by the drag the current exerts. Offset-free
//! MPC adds a constant disturbance force d per planned axis to the model,
//!
//! m v̇ = τ + d − D_l v − D_nl |v| v,
//!
//! estimates d̂ every step and hands it to the prediction ([`super::model::AxisModel::with_disturbance`]).
//! At steady state the estimate explains the measured motion, so the model predicts what the
//! plant does and the position error the QP drives to zero is the true one. Two estimators
//! ([`crate::scenario::OffsetFree`]):
//!
//! * `observer` (default): a Kalman filter per axis on (p, v, d) with the model's own dynamics,
//!   fed the measured position and velocity and the force commanded over the last period. It also
//!   *filters* the robot's estimate, so that the QP acts on a smoothed state: with `noisy`
//!   sensing the measurement noise the filter assumes is the sensing's own
//!   (`observer_position_sigma_m`, `observer_velocity_sigma_mps`), with ground truth it is tiny
//!   and the filter passes the measurement through. d̂ then follows the residual of the velocity
//!   prediction: it rejects a steady current without winding up while the robot dodges.
//! * `integral`: d̂ integrates the position error (d̂ ← d̂ + K_I T (p − p_ref)): classic integral
//!   action through the same channel; it winds up during dodges and large initial errors.
//!
//! Either way |d̂| is held within the τ bounds (a disturbance the actuators cannot cancel
//! cannot be rejected, and a larger estimate would only wind up).

use std::collections::VecDeque;

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};

use super::model::{AxisModel, ModelParams};
pub use crate::scenario::OffsetFree;

/// The noise levels the Kalman filter assumes (all standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverNoise {
    /// Measured position, m.
    pub position_sigma_m: f64,
    /// Measured velocity, m/s.
    pub velocity_sigma_mps: f64,
    /// Model error as an acceleration per step, m/s² (the plant's added mass, lag, …).
    pub accel_sigma_mps2: f64,
    /// Random walk of the disturbance force, N/√s.
    pub disturbance_sigma_n_per_sqrt_s: f64,
}

/// One axis of the filter: state (p, v, d) and its covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisFilter {
    x: Vector3<f64>,
    cov: Matrix3<f64>,
}

/// The estimate the MPC plans from, per world axis (unplanned axes: the measurement, d = 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateEstimate {
    /// Position, m.
    pub position_m: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Disturbance force d̂, N.
    pub disturbance_n: Vector3<f64>,
}

/// Prior standard deviation of the disturbance when the filter starts, N.
const INITIAL_DISTURBANCE_SIGMA_N: f64 = 0.3;

/// The offset-free estimator of one robot (state kept between control steps).
#[derive(Debug, Clone, PartialEq)]
pub struct DisturbanceObserver {
    mode: OffsetFree,
    noise: ObserverNoise,
    integral_gain_npms: f64,
    /// |d̂| bound per axis, N.
    limit_n: [f64; 3],
    filters: Option<[AxisFilter; 3]>,
    integral_n: Vector3<f64>,
    /// Control periods by which the measurements lag the present (the sensing latency).
    latency_steps: usize,
    /// The forces commanded over the last `latency_steps + 1` periods, newest last.
    forces_n: VecDeque<Vector3<f64>>,
}

impl DisturbanceObserver {
    /// An estimator in `mode`; `limit_n` bounds |d̂| per axis; the measurements lag the
    /// present by `latency_steps` control periods (`observer` compensates it).
    pub fn new(
        mode: OffsetFree,
        noise: ObserverNoise,
        integral_gain_npms: f64,
        limit_n: [f64; 3],
        latency_steps: usize,
    ) -> Self {
        Self {
            mode,
            noise,
            integral_gain_npms,
            limit_n,
            filters: None,
            integral_n: Vector3::zeros(),
            latency_steps,
            forces_n: VecDeque::with_capacity(latency_steps + 1),
        }
    }

    /// The estimate at this step from the measured `position_m`, `velocity_mps`, the force
    /// `last_force_n` commanded over the last `period_s` and, for `integral`, the reference
    /// position now; the first `dims` axes are planned (the others get d̂ = 0; the observer
    /// still filters their position and velocity).
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        params: &ModelParams,
        dims: usize,
        position_m: &Vector3<f64>,
        velocity_mps: &Vector3<f64>,
        last_force_n: &Vector3<f64>,
        reference_m: &Vector3<f64>,
        period_s: f64,
    ) -> StateEstimate {
        let mut out = StateEstimate {
            position_m: *position_m,
            velocity_mps: *velocity_mps,
            disturbance_n: Vector3::zeros(),
        };
        match self.mode {
            OffsetFree::Off => {}
            OffsetFree::Integral => {
                for a in 0..dims {
                    let e = position_m[a] - reference_m[a];
                    let d = self.integral_n[a] + self.integral_gain_npms * period_s * e;
                    self.integral_n[a] = d.clamp(-self.limit_n[a], self.limit_n[a]);
                }
                out.disturbance_n = self.integral_n;
            }
            OffsetFree::Observer => {
                let noise = self.noise;
                let limit = self.limit_n;
                let lag = self.latency_steps;
                if self.forces_n.len() > lag {
                    self.forces_n.pop_front();
                }
                self.forces_n.push_back(*last_force_n);
                // The measurement is the state `lag` periods ago: the filter advances that
                // delayed state with the force then, and the estimate is predicted forward
                // through the forces since (a robot that acts on old readings oscillates).
                let then_n = if self.forces_n.len() > lag {
                    self.forces_n[0]
                } else {
                    Vector3::zeros()
                };
                let since: Vec<Vector3<f64>> = self
                    .forces_n
                    .iter()
                    .skip(self.forces_n.len().saturating_sub(lag))
                    .copied()
                    .collect();
                let filters = self.filters.get_or_insert_with(|| {
                    let start = |a: usize| AxisFilter {
                        x: Vector3::new(position_m[a], velocity_mps[a], 0.0),
                        cov: Matrix3::from_diagonal(&Vector3::new(
                            noise.position_sigma_m.powi(2),
                            noise.velocity_sigma_mps.powi(2),
                            INITIAL_DISTURBANCE_SIGMA_N.powi(2),
                        )),
                    };
                    // The first step has no force history: the measurement is the estimate.
                    [start(0), start(1), start(2)]
                });
                // Every axis is filtered (the depth hold of a planar plan acts on the filtered
                // depth too); only the planned axes hand their disturbance to the prediction.
                for (a, f) in filters.iter_mut().enumerate() {
                    let model = AxisModel::linearised(
                        params.mass_kg[a],
                        params.linear_damping_nspm[a],
                        params.quadratic_damping_ns2pm2[a],
                        f.x[1],
                        period_s,
                    );
                    let y = Vector2::new(position_m[a], velocity_mps[a]);
                    f.step(&model, then_n[a], &y, &noise, limit[a]);
                    let (mut p, mut v, d) = (f.x[0], f.x[1], f.x[2]);
                    for force in &since {
                        // Euler of eq 9 with the disturbance, as the prediction model.
                        let drag = params.linear_damping_nspm[a] * v
                            + params.quadratic_damping_ns2pm2[a] * v.abs() * v;
                        p += period_s * v;
                        v += period_s * (force[a] + d - drag) / params.mass_kg[a];
                    }
                    out.position_m[a] = p;
                    out.velocity_mps[a] = v;
                    if a < dims {
                        out.disturbance_n[a] = d;
                    }
                }
            }
        }
        out
    }
}

impl AxisFilter {
    /// Predict over one period under `force_n` (and d̂), then correct with the measurement `y`
    /// = (p, v).
    fn step(
        &mut self,
        model: &AxisModel,
        force_n: f64,
        y: &Vector2<f64>,
        noise: &ObserverNoise,
        limit_n: f64,
    ) {
        let t = model.period_s;
        let g = model.input_gain_mpsn;
        // ξ⁺ = F ξ + (0, g τ + drift, 0): the model of eq 9–12 with the disturbance as a state.
        let f = Matrix3::new(1.0, t, 0.0, 0.0, model.velocity_gain, g, 0.0, 0.0, 1.0);
        let mut x = f * self.x;
        x[1] += g * force_n + model.drift_mps;
        let q = Matrix3::from_diagonal(&Vector3::new(
            0.0,
            (noise.accel_sigma_mps2 * t).powi(2),
            noise.disturbance_sigma_n_per_sqrt_s.powi(2) * t,
        ));
        let cov = f * self.cov * f.transpose() + q;
        let h = Matrix2x3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let r = Matrix2::new(
            noise.position_sigma_m.powi(2),
            0.0,
            0.0,
            noise.velocity_sigma_mps.powi(2),
        );
        let s = h * cov * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            // Degenerate noise: keep the prediction (never reached with validated sigmas > 0).
            self.x = x;
            self.cov = cov;
            return;
        };
        let k: Matrix3x2<f64> = cov * h.transpose() * s_inv;
        let innovation = y - h * x;
        let mut x = x + k * innovation;
        // Joseph form keeps the covariance symmetric and positive.
        let i_kh = Matrix3::identity() - k * h;
        let cov = i_kh * cov * i_kh.transpose() + k * r * k.transpose();
        x[2] = x[2].clamp(-limit_n, limit_n);
        if x.iter().all(|v| v.is_finite()) && cov.iter().all(|v| v.is_finite()) {
            self.x = x;
            self.cov = cov;
        } else {
            // A non-finite measurement must not poison the filter: restart from it next time.
            self.x = Vector3::new(y[0], y[1], 0.0);
        }
    }
}

/// Constant-velocity Kalman filters of the neighbours' estimates (one per neighbour, by its
/// index in [`super::ControlInput::neighbours`], per axis): with noisy sensing the VO cones are
/// built from smoothed positions and velocities, not from each step's raw reading.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NeighbourFilter {
    filters: Vec<[(Vector2<f64>, Matrix2<f64>); 3]>,
}

impl NeighbourFilter {
    /// `neighbours` filtered with measurement noise `noise` (its position and velocity sigmas)
    /// and a random acceleration of `accel_sigma_mps2`, one step of `period_s` after the last
    /// call. A changed number of neighbours restarts every filter from the readings.
    pub fn update(
        &mut self,
        neighbours: &[super::BodyEstimate],
        noise: &ObserverNoise,
        accel_sigma_mps2: f64,
        period_s: f64,
    ) -> Vec<super::BodyEstimate> {
        let mut out = Vec::with_capacity(neighbours.len());
        self.update_into(neighbours, noise, accel_sigma_mps2, period_s, 3, &mut out);
        out
    }

    /// [`Self::update`] into `out` (cleared first), over its buffer, filtering the first
    /// `filtered_axes` world axes only: a planar controller reads no neighbour's depth, which
    /// then passes through as read.
    pub fn update_into(
        &mut self,
        neighbours: &[super::BodyEstimate],
        noise: &ObserverNoise,
        accel_sigma_mps2: f64,
        period_s: f64,
        filtered_axes: usize,
        out: &mut Vec<super::BodyEstimate>,
    ) {
        out.clear();
        let start = |nb: &super::BodyEstimate| {
            std::array::from_fn(|a| {
                (
                    Vector2::new(nb.position_m[a], nb.velocity_mps[a]),
                    Matrix2::new(
                        noise.position_sigma_m.powi(2),
                        0.0,
                        0.0,
                        noise.velocity_sigma_mps.powi(2),
                    ),
                )
            })
        };
        if self.filters.len() != neighbours.len() {
            self.filters = neighbours.iter().map(start).collect();
            out.extend_from_slice(neighbours);
            return;
        }
        let t = period_s;
        let f = Matrix2::new(1.0, t, 0.0, 1.0);
        // White acceleration: the discrete constant-velocity process noise.
        let q = accel_sigma_mps2.powi(2)
            * Matrix2::new(t.powi(4) / 4.0, t.powi(3) / 2.0, t.powi(3) / 2.0, t * t);
        let r = Matrix2::new(
            noise.position_sigma_m.powi(2),
            0.0,
            0.0,
            noise.velocity_sigma_mps.powi(2),
        );
        // The gain and covariance update depend on the covariance only, and every filter starts
        // from the same one and sees the same F, Q, R: compute them once per distinct
        // covariance (bit for bit) instead of once per neighbour and axis.
        // (covariance before, its (gain, covariance after, whether that is finite) when S is
        // invertible)
        type GainFor = (Matrix2<f64>, Option<(Matrix2<f64>, Matrix2<f64>, bool)>);
        let mut cached: Option<GainFor> = None;
        for (nb, axes) in neighbours.iter().zip(self.filters.iter_mut()) {
            let mut filtered = *nb;
            for (a, (x, cov)) in axes.iter_mut().enumerate().take(filtered_axes) {
                let y = Vector2::new(nb.position_m[a], nb.velocity_mps[a]);
                let step = match &cached {
                    Some((c, step)) if c == cov => *step,
                    _ => {
                        let cp = f * *cov * f.transpose() + q;
                        let step = (cp + r).try_inverse().map(|s_inv| {
                            let k = cp * s_inv;
                            let i_k = Matrix2::identity() - k;
                            let cn = i_k * cp * i_k.transpose() + k * r * k.transpose();
                            (k, cn, cn.iter().all(|v| v.is_finite()))
                        });
                        cached = Some((*cov, step));
                        step
                    }
                };
                match step {
                    Some((k, cn, true)) => {
                        let xp = f * *x;
                        let xn = xp + k * (y - xp);
                        if xn.iter().all(|v| v.is_finite()) {
                            *x = xn;
                            *cov = cn;
                        } else {
                            // A non-finite reading: restart this axis from it.
                            *x = y;
                        }
                    }
                    _ => *x = y,
                }
                filtered.position_m[a] = x[0];
                filtered.velocity_mps[a] = x[1];
            }
            out.push(filtered);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(sigma_p: f64, sigma_v: f64) -> ObserverNoise {
        ObserverNoise {
            position_sigma_m: sigma_p,
            velocity_sigma_mps: sigma_v,
            accel_sigma_mps2: 0.02,
            disturbance_sigma_n_per_sqrt_s: 0.05,
        }
    }

    /// A body on the model's own dynamics held still by force `tau` against disturbance `d`.
    #[test]
    fn observer_finds_a_steady_force() {
        let p = ModelParams::default_controller();
        let mut obs =
            DisturbanceObserver::new(OffsetFree::Observer, noise(1e-4, 1e-4), 0.0, [1.5; 3], 0);
        // Plant: v' = v + T/m (τ + d − D v − Dnl |v| v), τ = 0, d = 0.3 N on x.
        let (mut x, mut v) = (0.0, 0.0);
        let mut est = None;
        for _ in 0..400 {
            let e = obs.update(
                &p,
                2,
                &Vector3::new(x, 0.0, 0.0),
                &Vector3::new(v, 0.0, 0.0),
                &Vector3::zeros(),
                &Vector3::zeros(),
                0.1,
            );
            est = Some(e);
            let drag = 2.0 * v + 18.0 * v.abs() * v;
            x += 0.1 * v;
            v += 0.1 * (0.3 - drag) / 6.5;
        }
        let e = est.unwrap();
        assert!(
            (e.disturbance_n.x - 0.3).abs() < 0.01,
            "{:?}",
            e.disturbance_n
        );
        assert!(e.disturbance_n.y.abs() < 1e-9);
        assert!(e.disturbance_n.z == 0.0);
    }

    #[test]
    fn integral_integrates_the_error_within_its_limit() {
        let mut obs =
            DisturbanceObserver::new(OffsetFree::Integral, noise(1e-4, 1e-4), 2.0, [0.5; 3], 0);
        let p = ModelParams::default_controller();
        // A robot held (0.1, −0.2) m off the reference for `steps` steps.
        let mut run = |steps: usize| {
            let mut last = Vector3::zeros();
            for _ in 0..steps {
                last = obs
                    .update(
                        &p,
                        2,
                        &Vector3::new(0.1, -0.2, 0.0),
                        &Vector3::zeros(),
                        &Vector3::zeros(),
                        &Vector3::zeros(),
                        0.1,
                    )
                    .disturbance_n;
            }
            last
        };
        let last = run(10);
        assert!((last.x - 0.2).abs() < 1e-12 && (last.y + 0.4).abs() < 1e-12);
        let last = run(100);
        assert_eq!((last.x, last.y), (0.5, -0.5));
    }
}
