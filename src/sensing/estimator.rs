//! The Appendix A Kalman filter: one per tracked robot or obstacle.
//!
//! State x = [x, y, v, θ]: plan position (m), speed along the course (m/s) and course (rad).
//! Transition (Appendix A): x += v cos θ Δt, y += v sin θ Δt, v and θ constant, linearised by
//! its Jacobian F (an extended Kalman filter, A.1). Process noise is continuous white
//! acceleration along the course and white turn rate, integrated through F over Δt, so any
//! split of an interval into steps gives the same covariance.
//!
//! Observations: the camera's plan position [x, y] (gated on its squared Mahalanobis distance),
//! and θ. The paper's θ observation is the heading; our robots can sway, so by default θ is
//! observed as the *course* of the track: the direction of the displacement between the latest
//! fix and the fix `course_baseline_s` before it, once that displacement is well above the
//! position noise. This also frees the filter from the polar model's blind spot (at v ≈ 0 a
//! wrong θ gets no correction from positions). With `heading_from_yaw` the IMU yaw is fed
//! instead, as the paper writes it.
//!
//! The speed is kept ≥ 0 (a negative speed is the same motion with θ + π). A track starts from a
//! first position; its second fix sets v and θ from the displacement (two-point start).

use std::collections::VecDeque;

use nalgebra::{Matrix2, Matrix4, RowVector4, Vector2, Vector4};

use crate::math::wrap_angle_euclid;
use crate::scenario::FilterConfig;

/// The sensing stage's angle wrap, (−π, π]: [`crate::math::wrap_angle_euclid`] (see there why
/// sensing keeps that variant), under the name `sensing::wrap_angle` it has always had.
pub use crate::math::wrap_angle_euclid as wrap_angle;

/// Fixes kept for the course observation.
const HISTORY_LEN: usize = 64;
/// A displacement observes the course once it is this many times its noise.
const COURSE_MIN_SNR: f64 = 3.0;
/// Shortest time between the first two fixes that starts the velocity, s.
const MIN_START_DT_S: f64 = 1e-3;

/// The noise and gate of one filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterParams {
    /// Standard deviation of a position fix per axis, m.
    pub position_sigma_m: f64,
    /// Standard deviation of a heading observation, rad.
    pub heading_sigma_rad: f64,
    /// Process noise: acceleration along the course (white, continuous), m/s².
    pub accel_sigma_mps2: f64,
    /// Process noise: turn rate (white, continuous), rad/s.
    pub turn_sigma_radps: f64,
    /// Gate on the squared Mahalanobis distance of a position fix.
    pub gate_chi2: f64,
    /// Baseline of the course observation, s (≤ 0: no course observation).
    pub course_baseline_s: f64,
    /// Standard deviation of the speed before it is observed, m/s.
    pub initial_speed_sigma_mps: f64,
}

/// `x` when it is a finite number > 0, else 0 (the filters' own guard on raw numbers).
fn nonneg(x: f64) -> f64 {
    if x.is_finite() && x > 0.0 {
        x
    } else {
        0.0
    }
}

impl FilterParams {
    /// The parameters of a robot's filter.
    pub fn robot(cfg: &FilterConfig) -> Self {
        Self::with(cfg, cfg.robot_accel_sigma_mps2, cfg.robot_turn_sigma_radps)
    }

    /// The parameters of an obstacle's filter.
    pub fn obstacle(cfg: &FilterConfig) -> Self {
        Self::with(
            cfg,
            cfg.obstacle_accel_sigma_mps2,
            cfg.obstacle_turn_sigma_radps,
        )
    }

    /// From a validated config: the measurement sigmas are at least
    /// [`crate::scenario::MIN_MEASUREMENT_SIGMA`] (a zero noise would make S singular).
    fn with(cfg: &FilterConfig, accel: f64, turn: f64) -> Self {
        Self {
            position_sigma_m: cfg.position_sigma_m,
            heading_sigma_rad: cfg.heading_sigma_rad,
            accel_sigma_mps2: accel,
            turn_sigma_radps: turn,
            gate_chi2: cfg.gate_chi2,
            course_baseline_s: cfg.course_baseline_s,
            initial_speed_sigma_mps: cfg.initial_speed_sigma_mps,
        }
    }
}

/// What became of one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateOutcome {
    /// Used; `nis` is its squared Mahalanobis distance.
    Accepted {
        /// Normalised innovation squared.
        nis: f64,
    },
    /// Outside the gate: not used.
    Rejected {
        /// Normalised innovation squared.
        nis: f64,
    },
}

impl UpdateOutcome {
    /// True when the observation was used.
    pub fn accepted(&self) -> bool {
        matches!(self, UpdateOutcome::Accepted { .. })
    }
}

/// The Appendix A filter of one body.
#[derive(Debug, Clone)]
pub struct TrackFilter {
    params: FilterParams,
    /// [x, y, v, θ] at `t_s`.
    x: Vector4<f64>,
    p: Matrix4<f64>,
    t_s: f64,
    /// False until a second fix has set v and θ.
    moving: bool,
    /// Accepted fixes (t, position), newest last.
    history: VecDeque<(f64, Vector2<f64>)>,
}

impl TrackFilter {
    /// A track at `position_m` at `t_s`, with position standard deviation `position_sigma_m`
    /// and unknown velocity.
    pub fn new(
        t_s: f64,
        position_m: Vector2<f64>,
        position_sigma_m: f64,
        params: FilterParams,
    ) -> Self {
        let sp2 = nonneg(position_sigma_m)
            .powi(2)
            .max(params.position_sigma_m.powi(2));
        Self {
            params,
            x: Vector4::new(position_m.x, position_m.y, 0.0, 0.0),
            p: Matrix4::from_diagonal(&Vector4::new(
                sp2,
                sp2,
                params.initial_speed_sigma_mps.powi(2),
                std::f64::consts::PI.powi(2),
            )),
            t_s,
            moving: false,
            history: VecDeque::new(),
        }
    }

    /// A track with a known plan velocity (e.g. a body known to start at rest).
    pub fn with_velocity(
        t_s: f64,
        position_m: Vector2<f64>,
        velocity_mps: Vector2<f64>,
        position_sigma_m: f64,
        params: FilterParams,
    ) -> Self {
        let mut f = Self::new(t_s, position_m, position_sigma_m, params);
        f.x[2] = velocity_mps.norm();
        f.x[3] = velocity_mps.y.atan2(velocity_mps.x);
        f.moving = true;
        f
    }

    /// The state [x, y, v, θ] and its covariance predicted to `t_s` (no change to the filter).
    pub fn predicted(&self, t_s: f64) -> (Vector4<f64>, Matrix4<f64>) {
        let dt = (t_s - self.t_s).max(0.0);
        if !self.moving {
            // Before the velocity is known the position spreads at the initial speed's sigma.
            let mut p = self.p;
            let spread = (self.params.initial_speed_sigma_mps * dt).powi(2);
            p[(0, 0)] += spread;
            p[(1, 1)] += spread;
            return (self.x, p);
        }
        let (s, c) = self.x[3].sin_cos();
        let v = self.x[2];
        let mut x = self.x;
        x[0] += v * c * dt;
        x[1] += v * s * dt;
        // Jacobian of the Appendix A transition.
        let mut f = Matrix4::identity();
        f[(0, 2)] = c * dt;
        f[(0, 3)] = -v * s * dt;
        f[(1, 2)] = s * dt;
        f[(1, 3)] = v * c * dt;
        let p = f * self.p * f.transpose() + self.process_noise(dt, v, s, c);
        (x, p)
    }

    /// ∫₀^Δt Φ(τ) L Σ Lᵀ Φ(τ)ᵀ dτ for white acceleration and turn rate.
    fn process_noise(&self, dt: f64, v: f64, s: f64, c: f64) -> Matrix4<f64> {
        let mut q = Matrix4::zeros();
        let terms = [
            (
                self.params.accel_sigma_mps2.powi(2),
                Vector4::new(c, s, 0.0, 0.0),
                Vector4::new(0.0, 0.0, 1.0, 0.0),
            ),
            (
                self.params.turn_sigma_radps.powi(2),
                Vector4::new(-v * s, v * c, 0.0, 0.0),
                Vector4::new(0.0, 0.0, 0.0, 1.0),
            ),
        ];
        for (var, a, b) in terms {
            // g(τ) = τ a + b.
            q += (a * a.transpose() * (dt.powi(3) / 3.0)
                + (a * b.transpose() + b * a.transpose()) * (dt * dt / 2.0)
                + b * b.transpose() * dt)
                * var;
        }
        q
    }

    /// Plan position at `t_s`, m.
    pub fn position_at(&self, t_s: f64) -> Vector2<f64> {
        let (x, _) = self.predicted(t_s);
        Vector2::new(x[0], x[1])
    }

    /// Plan position covariance at `t_s`, m².
    pub fn position_covariance_at(&self, t_s: f64) -> Matrix2<f64> {
        let (_, p) = self.predicted(t_s);
        p.fixed_view::<2, 2>(0, 0).into_owned()
    }

    /// The diagonal of the covariance of [x, y, v, θ] predicted to `t_s`.
    pub fn variance_at(&self, t_s: f64) -> Vector4<f64> {
        self.predicted(t_s).1.diagonal()
    }

    /// World plan velocity (v cos θ, v sin θ), m/s; zero until the velocity is known.
    pub fn velocity_mps(&self) -> Vector2<f64> {
        if !self.moving {
            return Vector2::zeros();
        }
        let (s, c) = self.x[3].sin_cos();
        Vector2::new(self.x[2] * c, self.x[2] * s)
    }

    fn advance(&mut self, t_s: f64) {
        // Out-of-order observations are applied at the filter's time.
        let t = t_s.max(self.t_s);
        let (x, p) = self.predicted(t);
        self.x = x;
        self.p = p;
        self.t_s = t;
    }

    /// Squared Mahalanobis distance of a position fix at `t_s`.
    pub fn position_nis(&self, t_s: f64, z_m: &Vector2<f64>) -> f64 {
        let (x, p) = self.predicted(t_s);
        let r = self.params.position_sigma_m.powi(2);
        let s = p.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::identity() * r;
        let nu = z_m - Vector2::new(x[0], x[1]);
        s.try_inverse()
            .map(|si| (nu.transpose() * si * nu)[0])
            .unwrap_or(f64::INFINITY)
    }

    /// Fuse a camera position fix at `t_s` (gated), then the course it implies.
    pub fn update_position(&mut self, t_s: f64, z_m: Vector2<f64>) -> UpdateOutcome {
        let nis = self.position_nis(t_s, &z_m);
        // NaN distances fail the gate too.
        if nis.is_nan() || nis > self.params.gate_chi2 {
            return UpdateOutcome::Rejected { nis };
        }
        if !self.moving {
            self.start_velocity(t_s, z_m);
            return UpdateOutcome::Accepted { nis };
        }
        self.advance(t_s);
        let r = self.params.position_sigma_m.powi(2);
        let mut h = nalgebra::Matrix2x4::zeros();
        h[(0, 0)] = 1.0;
        h[(1, 1)] = 1.0;
        let nu = z_m - Vector2::new(self.x[0], self.x[1]);
        let s = h * self.p * h.transpose() + Matrix2::identity() * r;
        let Some(si) = s.try_inverse() else {
            return UpdateOutcome::Rejected { nis };
        };
        let g = self.p * h.transpose() * si;
        self.x += g * nu;
        // Joseph form keeps P symmetric and positive.
        let ikh = Matrix4::identity() - g * h;
        self.p = ikh * self.p * ikh.transpose() + g * (Matrix2::identity() * r) * g.transpose();
        self.normalise();
        self.push_history(t_s, z_m);
        self.observe_course(t_s, z_m);
        UpdateOutcome::Accepted { nis }
    }

    /// First fixes: average positions, then start v and θ from the displacement (two-point start).
    fn start_velocity(&mut self, t_s: f64, z_m: Vector2<f64>) {
        let dt = t_s - self.t_s;
        let r = self.params.position_sigma_m.powi(2);
        if dt < MIN_START_DT_S {
            // Same instant: a weighted mean of the position.
            let w = self.p[(0, 0)] / (self.p[(0, 0)] + r);
            self.x[0] += w * (z_m.x - self.x[0]);
            self.x[1] += w * (z_m.y - self.x[1]);
            self.p[(0, 0)] *= 1.0 - w;
            self.p[(1, 1)] *= 1.0 - w;
            self.push_history(t_s, z_m);
            return;
        }
        let d = z_m - Vector2::new(self.x[0], self.x[1]);
        let var_d = self.p[(0, 0)] + r;
        let speed = d.norm() / dt;
        self.x = Vector4::new(z_m.x, z_m.y, speed, d.y.atan2(d.x));
        let mut p = Matrix4::zeros();
        p[(0, 0)] = r;
        p[(1, 1)] = r;
        p[(2, 2)] = var_d / (dt * dt);
        p[(3, 3)] = (var_d / d.norm_squared().max(1e-12)).min(std::f64::consts::PI.powi(2));
        // A fix is correlated with the speed it helped make (v = (z − z₀)/Δt).
        let (s, c) = self.x[3].sin_cos();
        p[(0, 2)] = r * c / dt;
        p[(2, 0)] = p[(0, 2)];
        p[(1, 2)] = r * s / dt;
        p[(2, 1)] = p[(1, 2)];
        self.p = p;
        self.t_s = t_s;
        self.moving = true;
        self.push_history(t_s, z_m);
    }

    fn push_history(&mut self, t_s: f64, z_m: Vector2<f64>) {
        self.history.push_back((t_s, z_m));
        while self.history.len() > HISTORY_LEN {
            self.history.pop_front();
        }
    }

    /// θ from the displacement over the course baseline, when it is well above the noise.
    fn observe_course(&mut self, t_s: f64, z_m: Vector2<f64>) {
        let b = self.params.course_baseline_s;
        if b <= 0.0 {
            return;
        }
        let Some(&(t0, z0)) = self.history.iter().rev().find(|(t, _)| *t <= t_s - b) else {
            return;
        };
        let d = z_m - z0;
        let var_d = 2.0 * self.params.position_sigma_m.powi(2);
        if d.norm_squared() < COURSE_MIN_SNR.powi(2) * var_d {
            return;
        }
        let span = t_s - t0;
        // Noise of the direction, plus the turns the baseline averages over.
        let r = var_d / d.norm_squared() + self.params.turn_sigma_radps.powi(2) * span / 3.0;
        self.update_angle(d.y.atan2(d.x), r);
    }

    /// Fuse a heading observation θ (e.g. the IMU's yaw, the paper's z = [x, y, θ]) at `t_s`.
    pub fn update_heading(&mut self, t_s: f64, heading_rad: f64) -> UpdateOutcome {
        if !self.moving {
            return UpdateOutcome::Rejected { nis: f64::INFINITY };
        }
        self.advance(t_s);
        let r = self.params.heading_sigma_rad.powi(2);
        let nis = wrap_angle_euclid(heading_rad - self.x[3]).powi(2) / (self.p[(3, 3)] + r);
        self.update_angle(heading_rad, r);
        UpdateOutcome::Accepted { nis }
    }

    fn update_angle(&mut self, theta_rad: f64, r: f64) {
        let h = RowVector4::new(0.0, 0.0, 0.0, 1.0);
        let nu = wrap_angle_euclid(theta_rad - self.x[3]);
        let s = self.p[(3, 3)] + r;
        if s.is_nan() || s <= 0.0 {
            return;
        }
        let g = self.p.column(3) / s;
        self.x += g * nu;
        let ikh = Matrix4::identity() - g * h;
        self.p = ikh * self.p * ikh.transpose() + g * g.transpose() * r;
        self.normalise();
    }

    /// v ≥ 0 and θ in (−π, π]: flip (v, θ) → (−v, θ + π) with the covariance.
    fn normalise(&mut self) {
        if self.x[2] < 0.0 {
            self.x[2] = -self.x[2];
            self.x[3] += std::f64::consts::PI;
            for k in 0..4 {
                if k != 2 {
                    self.p[(2, k)] = -self.p[(2, k)];
                    self.p[(k, 2)] = -self.p[(k, 2)];
                }
            }
        }
        self.x[3] = wrap_angle_euclid(self.x[3]);
        self.p = (self.p + self.p.transpose()) * 0.5;
    }
}

/// A linear filter of depth from the pressure sensor: state [z, ż], white acceleration.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFilter {
    x: Vector2<f64>,
    p: Matrix2<f64>,
    t_s: f64,
    sigma_m: f64,
    accel_sigma_mps2: f64,
}

impl DepthFilter {
    /// Start at `z_m` at `t_s`; readings have noise `sigma_m`, the body accelerates as white noise
    /// of `accel_sigma_mps2`.
    pub fn new(t_s: f64, z_m: f64, sigma_m: f64, accel_sigma_mps2: f64) -> Self {
        let sigma_m = nonneg(sigma_m).max(1e-5);
        Self {
            x: Vector2::new(z_m, 0.0),
            p: Matrix2::new(sigma_m * sigma_m, 0.0, 0.0, 0.01),
            t_s,
            sigma_m,
            accel_sigma_mps2: nonneg(accel_sigma_mps2),
        }
    }

    /// Fuse a pressure-sensor reading `z_m` at `t_s`.
    pub fn update(&mut self, t_s: f64, z_m: f64) {
        let dt = (t_s - self.t_s).max(0.0);
        let f = Matrix2::new(1.0, dt, 0.0, 1.0);
        let qa = self.accel_sigma_mps2.powi(2);
        let q = Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt) * qa;
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + q;
        self.t_s = t_s.max(self.t_s);
        let r = self.sigma_m.powi(2);
        let s = self.p[(0, 0)] + r;
        let g = Vector2::new(self.p[(0, 0)], self.p[(1, 0)]) / s;
        self.x += g * (z_m - self.x[0]);
        let ikh = Matrix2::identity() - g * nalgebra::RowVector2::new(1.0, 0.0);
        self.p = ikh * self.p * ikh.transpose() + g * g.transpose() * r;
    }

    /// Depth (world z) at `t_s`, m.
    pub fn z_at(&self, t_s: f64) -> f64 {
        self.x[0] + self.x[1] * (t_s - self.t_s).max(0.0)
    }

    /// Variance of the depth predicted to `t_s` (without the process noise since the last
    /// reading, which the next reading adds), m².
    pub fn z_variance_at(&self, t_s: f64) -> f64 {
        let dt = (t_s - self.t_s).max(0.0);
        self.p[(0, 0)] + 2.0 * dt * self.p[(0, 1)] + dt * dt * self.p[(1, 1)]
    }

    /// Vertical velocity, m/s.
    pub fn vz_mps(&self) -> f64 {
        self.x[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn params() -> FilterParams {
        FilterParams::obstacle(&FilterConfig::default())
    }

    #[test]
    fn prediction_follows_the_appendix_a_transition() {
        let f = TrackFilter::with_velocity(
            0.0,
            Vector2::new(1.0, 2.0),
            Vector2::new(0.0, 0.1),
            0.01,
            params(),
        );
        let p = f.position_at(2.0);
        assert!((p - Vector2::new(1.0, 2.2)).norm() < 1e-12);
        assert!((f.velocity_mps() - Vector2::new(0.0, 0.1)).norm() < 1e-12);
    }

    #[test]
    fn process_noise_is_independent_of_the_step_split() {
        let mut a = TrackFilter::with_velocity(
            0.0,
            Vector2::zeros(),
            Vector2::new(0.2, 0.0),
            0.01,
            FilterParams::robot(&FilterConfig::default()),
        );
        let b = a.clone();
        for k in 1..=10 {
            a.advance(k as f64 * 0.1);
        }
        let (_, pb) = b.predicted(1.0);
        // Straight-line motion with θ = 0: the split does not matter for the position block.
        assert!(
            (a.p - pb).norm() < 1e-9 * pb.norm().max(1.0),
            "{} vs {}",
            a.p,
            pb
        );
    }

    #[test]
    fn starts_velocity_from_two_fixes_in_any_direction() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for heading in [0.0f64, 1.0, 2.0, -2.5, std::f64::consts::FRAC_PI_2] {
            let v = Vector2::new(heading.cos(), heading.sin()) * 0.1;
            let mut f = TrackFilter::new(0.0, Vector2::zeros(), 0.01, params());
            for k in 1..=40 {
                let t = k as f64 * 0.1;
                let n: f64 = StandardNormal.sample(&mut rng);
                let m: f64 = StandardNormal.sample(&mut rng);
                let z = v * t + Vector2::new(n, m) * 0.005;
                assert!(
                    f.update_position(t, z).accepted(),
                    "heading {heading} k {k}"
                );
            }
            assert!(
                (f.velocity_mps() - v).norm() < 0.01,
                "{heading}: {}",
                f.velocity_mps()
            );
        }
    }

    #[test]
    fn depth_filter_converges() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut f = DepthFilter::new(0.0, -0.5, 0.005, 0.01);
        for k in 1..=100 {
            let t = k as f64 * 0.1;
            let n: f64 = StandardNormal.sample(&mut rng);
            f.update(t, -0.5 - 0.02 * t + 0.005 * n);
        }
        assert!((f.vz_mps() + 0.02).abs() < 0.02, "{}", f.vz_mps());
        assert!((f.z_at(10.0) + 0.7).abs() < 0.01);
    }
}
