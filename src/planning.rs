//! Planning: each robot's reference trajectory, sampled over the controller's horizon.
//!
//! A robot's own reference is `hold`, a `line` from its start to `end_m`, or `waypoints`
//! through `points_m`, travelled at `speed_mps` from t = 0 and then held at the last point
//! (SPEC §5, the pool runs of Tables 3–4).

use nalgebra::Vector3;

use crate::control::ReferenceHorizon;
use crate::scenario::{ReferenceConfig, ReferenceKind, RobotConfig};

/// Goal tolerance when the scenario gives none, m.
pub const DEFAULT_GOAL_TOLERANCE_M: f64 = 0.05;

/// A piecewise-linear reference travelled at constant speed, then held at its end.
#[derive(Debug, Clone, PartialEq)]
pub struct PathReference {
    /// Vertices, the first being the start, m.
    points_m: Vec<Vector3<f64>>,
    /// Arc length at each vertex, m.
    arc_m: Vec<f64>,
    /// Speed along the path, m/s (0 for hold).
    speed_mps: f64,
    /// Yaw the robot should keep, rad.
    yaw_rad: f64,
    /// Distance to the end under which the goal counts as reached, m.
    goal_tolerance_m: f64,
}

impl PathReference {
    /// The reference of a robot as its scenario block describes it.
    pub fn from_robot(robot: &RobotConfig) -> Self {
        let start = Vector3::from(robot.start_m);
        Self::from_config(start, robot.yaw_rad, &robot.reference)
    }

    /// A reference from `start_m` following `config`, keeping `yaw_rad`.
    pub fn from_config(start_m: Vector3<f64>, yaw_rad: f64, config: &ReferenceConfig) -> Self {
        let mut points_m = vec![start_m];
        match config.kind {
            ReferenceKind::Hold => {}
            ReferenceKind::Line => points_m.extend(config.end_m.map(Vector3::from)),
            ReferenceKind::Waypoints => {
                points_m.extend(config.points_m.iter().copied().map(Vector3::from))
            }
        }
        let mut arc_m = Vec::with_capacity(points_m.len());
        let mut total = 0.0;
        for (i, p) in points_m.iter().enumerate() {
            if i > 0 {
                total += (p - points_m[i - 1]).norm();
            }
            arc_m.push(total);
        }
        let speed_mps = match config.kind {
            ReferenceKind::Hold => 0.0,
            _ => config.speed_mps.unwrap_or(0.0).max(0.0),
        };
        Self {
            points_m,
            arc_m,
            speed_mps,
            yaw_rad,
            goal_tolerance_m: config.goal_tolerance_m.unwrap_or(DEFAULT_GOAL_TOLERANCE_M),
        }
    }

    /// Total path length, m.
    pub fn length_m(&self) -> f64 {
        self.arc_m.last().copied().unwrap_or(0.0)
    }

    /// The final point, m.
    pub fn goal_m(&self) -> Vector3<f64> {
        self.points_m.last().copied().unwrap_or_else(Vector3::zeros)
    }

    /// Distance to the goal under which it counts as reached, m.
    pub fn goal_tolerance_m(&self) -> f64 {
        self.goal_tolerance_m
    }

    /// Time the reference reaches its end, s (0 for hold).
    pub fn duration_s(&self) -> f64 {
        if self.speed_mps > 0.0 {
            self.length_m() / self.speed_mps
        } else {
            0.0
        }
    }

    /// Reference position (m) and velocity (m/s) at time `t_s`.
    pub fn sample(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let s = (self.speed_mps * t_s.max(0.0)).min(self.length_m());
        if self.speed_mps <= 0.0 || s >= self.length_m() {
            return (self.goal_m(), Vector3::zeros());
        }
        // The segment holding arc length s (the arc is short: a linear scan is fine).
        let seg = self
            .arc_m
            .windows(2)
            .position(|w| s < w[1])
            .unwrap_or(self.arc_m.len().saturating_sub(2));
        let (a, b) = (self.points_m[seg], self.points_m[seg + 1]);
        let len = self.arc_m[seg + 1] - self.arc_m[seg];
        if len <= 0.0 {
            return (b, Vector3::zeros());
        }
        let dir = (b - a) / len;
        (a + dir * (s - self.arc_m[seg]), dir * self.speed_mps)
    }

    /// The reference at t, t + T, …, t + np·T.
    pub fn horizon(&self, t_s: f64, period_s: f64, np: usize) -> ReferenceHorizon {
        let mut h = ReferenceHorizon {
            position_m: Vec::with_capacity(np + 1),
            velocity_mps: Vec::with_capacity(np + 1),
            yaw_rad: self.yaw_rad,
        };
        for k in 0..=np {
            let (p, v) = self.sample(t_s + k as f64 * period_s);
            h.position_m.push(p);
            h.velocity_mps.push(v);
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line() -> PathReference {
        PathReference::from_config(
            Vector3::new(0.0, 0.0, -0.3),
            0.0,
            &ReferenceConfig {
                kind: ReferenceKind::Waypoints,
                points_m: vec![[1.0, 0.0, -0.3], [1.0, 2.0, -0.3]],
                speed_mps: Some(0.5),
                ..ReferenceConfig::default()
            },
        )
    }

    #[test]
    fn waypoints_are_travelled_at_speed_then_held() {
        let r = line();
        assert!((r.length_m() - 3.0).abs() < 1e-12);
        assert!((r.duration_s() - 6.0).abs() < 1e-12);
        let (p, v) = r.sample(1.0);
        assert!((p - Vector3::new(0.5, 0.0, -0.3)).norm() < 1e-12);
        assert!((v - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        let (p, v) = r.sample(3.0);
        assert!((p - Vector3::new(1.0, 0.5, -0.3)).norm() < 1e-12);
        assert!((v - Vector3::new(0.0, 0.5, 0.0)).norm() < 1e-12);
        let (p, v) = r.sample(100.0);
        assert_eq!(p, r.goal_m());
        assert_eq!(v, Vector3::zeros());
    }

    #[test]
    fn horizon_samples_every_period() {
        let h = line().horizon(0.0, 0.1, 20);
        assert_eq!(h.position_m.len(), 21);
        assert!((h.position_m[20].x - 1.0).abs() < 1e-12);
    }
}
