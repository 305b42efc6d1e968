//! `noisy` sensing: ground truth, delayed by a latency and with white Gaussian sensor noise.
//!
//! The delay line keeps the true states of recent control steps and interpolates linearly
//! between the two samples around t − latency (yaw along the shorter arc), so any latency works,
//! not only whole control periods; before the first sample is that old, the first one is held.
//! Noise is drawn afresh for each reading, in a fixed order (robots, then obstacles; position
//! x, y, z, velocity x, y, z, yaw, yaw rate) from one ChaCha8 stream: runs are reproducible.

use std::collections::VecDeque;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::math::wrap_angle_euclid;
use crate::scenario::NoiseConfig;
use crate::world::BodyState;

/// One sample of the delay line: time and true states.
#[derive(Debug, Clone)]
struct Sample {
    t_s: f64,
    robots: Vec<BodyState>,
    obstacles: Vec<BodyState>,
}

/// Standard deviations actually used (negative or non-finite configuration values count as 0).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sigmas {
    position_m: f64,
    velocity_mps: f64,
    depth_m: f64,
    yaw_rad: f64,
    yaw_rate_radps: f64,
}

/// Truth + noise + latency.
#[derive(Debug, Clone)]
pub struct NoisySensor {
    sigmas: Sigmas,
    latency_s: f64,
    rng: ChaCha8Rng,
    history: VecDeque<Sample>,
}

impl NoisySensor {
    /// A sensor with `config`'s (validated) noise and latency, drawing from `seed`.
    pub fn new(config: &NoiseConfig, seed: u64) -> Self {
        Self {
            sigmas: Sigmas {
                position_m: config.position_sigma_m,
                velocity_mps: config.velocity_sigma_mps,
                depth_m: config.depth_sigma_m,
                yaw_rad: config.yaw_sigma_rad,
                yaw_rate_radps: config.yaw_rate_sigma_radps,
            },
            latency_s: config.latency_s,
            rng: ChaCha8Rng::seed_from_u64(seed),
            history: VecDeque::new(),
        }
    }

    /// The readings at `t_s` of robots and obstacles whose true states are given.
    pub fn sense(
        &mut self,
        t_s: f64,
        robots: &[BodyState],
        obstacles: &[BodyState],
    ) -> (Vec<BodyState>, Vec<BodyState>) {
        self.history.push_back(Sample {
            t_s,
            robots: robots.to_vec(),
            obstacles: obstacles.to_vec(),
        });
        let (mut r, mut o) = self.delayed(t_s - self.latency_s);
        for s in r.iter_mut().chain(o.iter_mut()) {
            self.add_noise(s);
        }
        // Bodies that appeared after the delayed sample are seen as they are now.
        r.extend_from_slice(robots.get(r.len()..).unwrap_or(&[]));
        o.extend_from_slice(obstacles.get(o.len()..).unwrap_or(&[]));
        (r, o)
    }

    /// True states at `t_s` from the delay line (dropping samples no longer needed).
    fn delayed(&mut self, t_s: f64) -> (Vec<BodyState>, Vec<BodyState>) {
        // Keep exactly one sample at or before t_s.
        while self.history.len() >= 2 && self.history[1].t_s <= t_s {
            self.history.pop_front();
        }
        let Some(a) = self.history.front() else {
            return (Vec::new(), Vec::new());
        };
        match self.history.get(1) {
            Some(b) if t_s > a.t_s && b.t_s > a.t_s => {
                let w = ((t_s - a.t_s) / (b.t_s - a.t_s)).clamp(0.0, 1.0);
                (
                    lerp_all(&a.robots, &b.robots, w),
                    lerp_all(&a.obstacles, &b.obstacles, w),
                )
            }
            _ => (a.robots.clone(), a.obstacles.clone()),
        }
    }

    fn normal(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            // Keep the stream's order independent of which sigmas are zero.
            let _: f64 = self.rng.sample(StandardNormal);
            return 0.0;
        }
        let n: f64 = self.rng.sample(StandardNormal);
        n * sigma
    }

    fn add_noise(&mut self, s: &mut BodyState) {
        let sg = self.sigmas;
        s.position_m += Vector3::new(
            self.normal(sg.position_m),
            self.normal(sg.position_m),
            self.normal(sg.depth_m),
        );
        s.velocity_mps += Vector3::new(
            self.normal(sg.velocity_mps),
            self.normal(sg.velocity_mps),
            self.normal(sg.velocity_mps),
        );
        s.yaw_rad = wrap_angle_euclid(s.yaw_rad + self.normal(sg.yaw_rad));
        s.yaw_rate_radps += self.normal(sg.yaw_rate_radps);
    }
}

fn lerp_all(a: &[BodyState], b: &[BodyState], w: f64) -> Vec<BodyState> {
    a.iter().zip(b).map(|(a, b)| lerp(a, b, w)).collect()
}

fn lerp(a: &BodyState, b: &BodyState, w: f64) -> BodyState {
    BodyState {
        position_m: a.position_m + (b.position_m - a.position_m) * w,
        velocity_mps: a.velocity_mps + (b.velocity_mps - a.velocity_mps) * w,
        yaw_rad: wrap_angle_euclid(a.yaw_rad + wrap_angle_euclid(b.yaw_rad - a.yaw_rad) * w),
        yaw_rate_radps: a.yaw_rate_radps + (b.yaw_rate_radps - a.yaw_rate_radps) * w,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(x: f64, yaw: f64) -> BodyState {
        BodyState {
            position_m: Vector3::new(x, 0.0, -0.5),
            velocity_mps: Vector3::new(0.1, 0.0, 0.0),
            yaw_rad: yaw,
            yaw_rate_radps: 0.0,
        }
    }

    fn quiet(latency_s: f64) -> NoiseConfig {
        NoiseConfig {
            position_sigma_m: 0.0,
            velocity_sigma_mps: 0.0,
            depth_sigma_m: 0.0,
            yaw_sigma_rad: 0.0,
            yaw_rate_sigma_radps: 0.0,
            latency_s,
        }
    }

    #[test]
    fn interpolated_latency() {
        let mut s = NoisySensor::new(&quiet(0.15), 1);
        let mut seen = Vec::new();
        for k in 0..10 {
            let t = k as f64 * 0.1;
            let (r, _) = s.sense(t, &[state(t, 3.1 + t)], &[]);
            seen.push(r[0]);
        }
        // Held at the first sample, then x(t − 0.15) = t − 0.15.
        assert_eq!(seen[0].position_m.x, 0.0);
        assert_eq!(seen[1].position_m.x, 0.0);
        for (k, r) in seen.iter().enumerate().skip(2) {
            let want = k as f64 * 0.1 - 0.15;
            assert!(
                (r.position_m.x - want).abs() < 1e-12,
                "{k}: {}",
                r.position_m.x
            );
            assert!((wrap_angle_euclid(r.yaw_rad - (3.1 + want))).abs() < 1e-12);
        }
    }
}
