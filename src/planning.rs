//! Planning: each robot's reference trajectory, sampled over the controller's horizon.
//!
//! A robot's own reference is `hold`, a `line` from its start to `end_m`, or `waypoints`
//! through `points_m`, travelled at `speed_mps` from t = 0 and then held at the last point
//! (SPEC §5, the pool runs of Tables 3–4). Members of a formation instead track the virtual
//! structure (§2.3): P_Wi(t) = R(θ(t)) P_Fi + T(t) (eq 7–8), whose centre T(t) follows a sine
//! (eq 34), a line or waypoints. We read "Y_F points along the motion" as
//! θ = heading − π/2, with heading = atan2(ẏ, ẋ) of the centre.

use nalgebra::{Rotation3, Vector3};

use crate::model::{Model, RobotModel};
use crate::scenario::{
    CenterConfig, CenterKind, FormationConfig, FormationShape, ReferenceConfig, ReferenceKind,
};

/// The reference over the prediction horizon: sample k is at t + k·T, k = 0..=Np.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReferenceHorizon {
    /// Reference positions, m.
    pub position_m: Vec<Vector3<f64>>,
    /// Reference velocities, m/s.
    pub velocity_mps: Vec<Vector3<f64>>,
    /// Reference yaw, rad.
    pub yaw_rad: f64,
}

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
    pub yaw_rad: f64,
    /// Distance to the end under which the goal counts as reached, m.
    goal_tolerance_m: f64,
}

impl PathReference {
    /// The reference of a robot as its scenario block describes it.
    pub fn from_robot(robot: &RobotModel) -> Self {
        Self::from_config(
            robot.start_m,
            robot.yaw_rad,
            &robot.reference,
            robot.goal_tolerance_m,
        )
    }

    /// A reference from `start_m` following `config` (validated), keeping `yaw_rad`.
    pub fn from_config(
        start_m: Vector3<f64>,
        yaw_rad: f64,
        config: &ReferenceConfig,
        goal_tolerance_m: f64,
    ) -> Self {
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
            _ => config.speed_mps.unwrap_or(0.0),
        };
        Self {
            points_m,
            arc_m,
            speed_mps,
            yaw_rad,
            goal_tolerance_m,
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
}

/// The centre trajectory P_VS(t) of a virtual structure.
#[derive(Debug, Clone, PartialEq)]
pub enum CenterTrajectory {
    /// Eq 34: x = x0 + v t, y = y0 + A sin(ω t), z = z0, until `end_s`.
    Sine {
        /// Position at t = 0, m.
        start_m: Vector3<f64>,
        /// Speed along x, m/s.
        speed_mps: f64,
        /// Amplitude A, m.
        amplitude_m: f64,
        /// Angular rate ω, rad/s.
        rate_radps: f64,
        /// Time the centre stops, s.
        end_s: f64,
    },
    /// A line or waypoints at constant speed.
    Path(PathReference),
}

impl CenterTrajectory {
    /// The centre described by `config`; a sine without `duration_s` runs for `run_duration_s`.
    pub fn from_config(config: &CenterConfig, run_duration_s: f64) -> Self {
        let start_m = Vector3::from(config.start_m);
        match config.kind {
            CenterKind::Sine => Self::Sine {
                start_m,
                speed_mps: config.speed_mps,
                amplitude_m: config.amplitude_m,
                rate_radps: config.angular_rate_radps,
                end_s: config.duration_s.unwrap_or(run_duration_s),
            },
            CenterKind::Line | CenterKind::Waypoints => {
                let kind = if config.kind == CenterKind::Line {
                    ReferenceKind::Line
                } else {
                    ReferenceKind::Waypoints
                };
                Self::Path(PathReference::from_config(
                    start_m,
                    0.0,
                    &ReferenceConfig {
                        kind,
                        end_m: config.end_m,
                        points_m: config.points_m.clone(),
                        speed_mps: Some(config.speed_mps),
                        goal_tolerance_m: None,
                    },
                    0.0,
                ))
            }
        }
    }

    /// Centre position (m) and velocity (m/s) at `t_s`.
    pub fn sample(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Self::Sine {
                start_m,
                speed_mps,
                amplitude_m,
                rate_radps,
                end_s,
            } => {
                let t = t_s.clamp(0.0, *end_s);
                let p = start_m
                    + Vector3::new(speed_mps * t, amplitude_m * (rate_radps * t).sin(), 0.0);
                let v = if t_s < *end_s {
                    Vector3::new(
                        *speed_mps,
                        amplitude_m * rate_radps * (rate_radps * t).cos(),
                        0.0,
                    )
                } else {
                    Vector3::zeros()
                };
                (p, v)
            }
            Self::Path(p) => p.sample(t_s),
        }
    }

    /// Time the centre stops, s.
    pub fn end_s(&self) -> f64 {
        match self {
            Self::Sine { end_s, .. } => *end_s,
            Self::Path(p) => p.duration_s(),
        }
    }

    /// Heading of the motion at `t_s`, rad: atan2(ẏ, ẋ); held from just before the end once stopped.
    pub fn heading_rad(&self, t_s: f64) -> f64 {
        let (_, mut v) = self.sample(t_s);
        if v.xy().norm() < 1e-12 {
            v = self.sample(self.end_s() - 1e-6).1;
        }
        if v.xy().norm() < 1e-12 {
            0.0
        } else {
            v.y.atan2(v.x)
        }
    }
}

/// The offsets P_Fi of a formation's members in the formation frame, m.
pub fn formation_offsets(config: &FormationConfig, members: usize) -> Vec<Vector3<f64>> {
    match config.shape {
        FormationShape::Offsets => config
            .offsets_m
            .iter()
            .copied()
            .map(Vector3::from)
            .collect(),
        FormationShape::Triangle => {
            let d = config.side_m.unwrap_or(1.0);
            // Apex ahead on +Y_F, base behind; centroid at the centre.
            let tri = [
                Vector3::new(0.0, d / 3f64.sqrt(), 0.0),
                Vector3::new(-d / 2.0, -d / (2.0 * 3f64.sqrt()), 0.0),
                Vector3::new(d / 2.0, -d / (2.0 * 3f64.sqrt()), 0.0),
            ];
            (0..members).map(|i| tri[i % 3]).collect()
        }
    }
}

/// A robot's reference: its own path, or its slot in the virtual structure.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// Its own line / waypoints / hold.
    Path(PathReference),
    /// A member of a formation: P_W = R(θ) P_F + T (eq 7–8).
    Formation {
        /// The centre trajectory.
        center: CenterTrajectory,
        /// This member's offset P_F, m.
        offset_f_m: Vector3<f64>,
        /// Rotate the offset with the heading.
        rotate: bool,
        /// Yaw the robot keeps, rad.
        yaw_rad: f64,
        /// Distance to the goal under which it counts as reached, m.
        goal_tolerance_m: f64,
    },
}

/// Most samples [`Reference::length_m`] sums over (a centre that moves for 1000 s is sampled
/// every 0.01 s; a longer one more coarsely, so that setting up a run stays quick).
pub const MAX_LENGTH_SAMPLES: f64 = 100_000.0;

/// Step of the central difference for formation reference velocities, s.
const VELOCITY_FD_S: f64 = 1e-4;

impl Reference {
    /// Every robot's reference in `model`.
    pub fn for_model(model: &Model) -> Vec<Reference> {
        let robots = model.robots();
        let mut refs: Vec<Reference> = robots
            .iter()
            .map(|r| Reference::Path(PathReference::from_robot(r)))
            .collect();
        if let Some(f) = &model.scenario().formation {
            let members: Vec<usize> = f
                .members
                .clone()
                .unwrap_or_else(|| (0..robots.len()).collect());
            let offsets = formation_offsets(f, members.len());
            let center = CenterTrajectory::from_config(&f.center, model.duration_s());
            for (slot, &i) in members.iter().enumerate() {
                if let (Some(r), Some(off)) = (refs.get_mut(i), offsets.get(slot)) {
                    *r = Reference::Formation {
                        center: center.clone(),
                        offset_f_m: *off,
                        rotate: f.rotate_with_heading,
                        yaw_rad: robots[i].yaw_rad,
                        goal_tolerance_m: robots[i].goal_tolerance_m,
                    };
                }
            }
        }
        refs
    }

    fn formation_position(
        center: &CenterTrajectory,
        offset_f_m: &Vector3<f64>,
        rotate: bool,
        t_s: f64,
    ) -> Vector3<f64> {
        let (c, _) = center.sample(t_s);
        let off = if rotate {
            let theta = center.heading_rad(t_s) - std::f64::consts::FRAC_PI_2;
            Rotation3::from_axis_angle(&Vector3::z_axis(), theta) * offset_f_m
        } else {
            *offset_f_m
        };
        c + off
    }

    /// Reference position (m) and velocity (m/s) at `t_s`.
    pub fn sample(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Self::Path(p) => p.sample(t_s),
            Self::Formation {
                center,
                offset_f_m,
                rotate,
                ..
            } => {
                let p = Self::formation_position(center, offset_f_m, *rotate, t_s);
                if t_s >= center.end_s() {
                    return (p, Vector3::zeros());
                }
                let h = VELOCITY_FD_S;
                let a = Self::formation_position(center, offset_f_m, *rotate, (t_s - h).max(0.0));
                let b = Self::formation_position(center, offset_f_m, *rotate, t_s + h);
                (p, (b - a) / (t_s + h - (t_s - h).max(0.0)))
            }
        }
    }

    /// The final point of the reference, m.
    pub fn goal_m(&self) -> Vector3<f64> {
        match self {
            Self::Path(p) => p.goal_m(),
            Self::Formation { center, .. } => self.sample(center.end_s()).0,
        }
    }

    /// Distance to the goal under which it counts as reached, m.
    pub fn goal_tolerance_m(&self) -> f64 {
        match self {
            Self::Path(p) => p.goal_tolerance_m(),
            Self::Formation {
                goal_tolerance_m, ..
            } => *goal_tolerance_m,
        }
    }

    /// Length of the reference path, m (formations: integrated at 0.01 s, or in
    /// [`MAX_LENGTH_SAMPLES`] equal steps when the centre moves longer than that allows).
    pub fn length_m(&self) -> f64 {
        match self {
            Self::Path(p) => p.length_m(),
            Self::Formation { center, .. } => {
                let end = center.end_s();
                let n = (end / 0.01).ceil().clamp(1.0, MAX_LENGTH_SAMPLES) as usize;
                let mut len = 0.0;
                let mut last = self.sample(0.0).0;
                for k in 1..=n {
                    let p = self.sample(end * k as f64 / n as f64).0;
                    len += (p - last).norm();
                    last = p;
                }
                len
            }
        }
    }

    /// The reference at t, t + T, …, t + np·T.
    pub fn horizon(&self, t_s: f64, period_s: f64, np: usize) -> ReferenceHorizon {
        let yaw_rad = match self {
            Self::Path(p) => p.yaw_rad,
            Self::Formation { yaw_rad, .. } => *yaw_rad,
        };
        let mut h = ReferenceHorizon {
            position_m: Vec::with_capacity(np + 1),
            velocity_mps: Vec::with_capacity(np + 1),
            yaw_rad,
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
            0.05,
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
    fn eq34_formation_members_keep_their_offsets_about_the_centre() {
        let cfg = FormationConfig {
            center: CenterConfig {
                kind: CenterKind::Sine,
                start_m: [0.0, 3.0, 0.0],
                end_m: None,
                points_m: vec![],
                speed_mps: 0.1,
                amplitude_m: 1.0,
                angular_rate_radps: 0.1,
                duration_s: Some(150.0),
            },
            shape: FormationShape::Triangle,
            side_m: Some(1.0),
            offsets_m: vec![],
            members: None,
            rotate_with_heading: true,
        };
        let center = CenterTrajectory::from_config(&cfg.center, 150.0);
        let offsets = formation_offsets(&cfg, 3);
        let refs: Vec<Reference> = offsets
            .iter()
            .map(|o| Reference::Formation {
                center: center.clone(),
                offset_f_m: *o,
                rotate: true,
                yaw_rad: 0.0,
                goal_tolerance_m: 0.05,
            })
            .collect();
        for t in [0.0, 7.3, 20.0, 55.0] {
            let (c, cv) = center.sample(t);
            // eq 34
            assert!((c - Vector3::new(0.1 * t, 3.0 + (0.1 * t).sin(), 0.0)).norm() < 1e-12);
            let ps: Vec<_> = refs.iter().map(|r| r.sample(t).0).collect();
            // The triangle keeps its side and its centroid on the centre.
            for (i, j) in [(0, 1), (1, 2), (0, 2)] {
                assert!(((ps[i] - ps[j]).norm() - 1.0).abs() < 1e-9);
            }
            assert!(((ps[0] + ps[1] + ps[2]) / 3.0 - c).norm() < 1e-9);
            // The apex (+Y_F) points along the motion.
            let ahead = (ps[0] - c).normalize();
            assert!((ahead - cv.normalize()).norm() < 1e-9);
            // Member velocities match the derivative of their positions.
            let (p0, v0) = refs[1].sample(t + 1.0);
            let (p1, _) = refs[1].sample(t + 1.001);
            assert!(((p1 - p0) / 0.001 - v0).norm() < 1e-3);
        }
    }

    #[test]
    fn horizon_samples_every_period() {
        let h = Reference::Path(line()).horizon(0.0, 0.1, 20);
        assert_eq!(h.position_m.len(), 21);
        assert!((h.position_m[20].x - 1.0).abs() < 1e-12);
    }
}
