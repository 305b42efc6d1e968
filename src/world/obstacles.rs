//! Path kinematics of a moving obstacle (SPEC §4), independent of rapier.
//!
//! The obstacle waits `start_delay_s`, then travels along the polyline start → end (`line`) or
//! start → points (`waypoints`) at its speed. At the end it stops, bounces (reverses along the
//! same path, forever) or loops (`line`: jumps back to the start; `waypoints`: the path is closed by
//! a last leg back to the start, so the motion stays continuous).
//!
//! Speed: constant `speed_mps`, or with `speed_range_mps = [min, max]` a seeded wander: every
//! `speed_change_period_s` (default 2 s) a new target speed is drawn uniformly in [min, max] and
//! the speed ramps linearly to it over the period (it starts at `speed_mps` clamped into the
//! range). A convex combination of values in the range stays in the range. The distance travelled
//! is the exact integral of that piecewise-linear speed. Draws come from a ChaCha8Rng seeded from
//! the scenario seed, a fixed stream constant and the obstacle's index.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::math::splitmix64;
use crate::scenario::{PathConfig, PathEnd, PathKind};

/// Stream constant of the obstacle-speed random draws.
const SPEED_STREAM: u64 = 0x0b57_ac1e_5eed_0001;
/// Default period between speed targets, s.
const DEFAULT_SPEED_PERIOD_S: f64 = 2.0;

/// The seeded speed wander: piecewise-linear speed between random targets.
#[derive(Debug, Clone)]
struct Wander {
    rng: ChaCha8Rng,
    min_mps: f64,
    max_mps: f64,
    period_s: f64,
    /// Start of the present ramp, s since the obstacle started moving.
    seg_start_s: f64,
    from_mps: f64,
    to_mps: f64,
}

impl Wander {
    fn speed_at(&self, tau_s: f64) -> f64 {
        let a = ((tau_s - self.seg_start_s) / self.period_s).clamp(0.0, 1.0);
        self.from_mps + a * (self.to_mps - self.from_mps)
    }

    fn draw(&mut self) -> f64 {
        if self.max_mps > self.min_mps {
            self.rng.random_range(self.min_mps..=self.max_mps)
        } else {
            self.min_mps
        }
    }

    /// Exact distance travelled from `t0` to `t1` (moving time), advancing the ramps.
    fn distance(&mut self, mut t0: f64, t1: f64) -> f64 {
        let mut d = 0.0;
        while t0 < t1 {
            let seg_end = self.seg_start_s + self.period_s;
            let b = t1.min(seg_end);
            d += 0.5 * (self.speed_at(t0) + self.speed_at(b)) * (b - t0);
            t0 = b;
            if b >= seg_end {
                self.seg_start_s = seg_end;
                self.from_mps = self.to_mps;
                self.to_mps = self.draw();
            }
        }
        d
    }
}

/// An obstacle's path and its progress along it.
#[derive(Debug, Clone)]
pub struct ObstaclePath {
    vertices: Vec<Vector3<f64>>,
    /// Arc length at each vertex.
    cumulative_m: Vec<f64>,
    at_end: PathEnd,
    /// `loop` on a `line`: jump back instead of driving back.
    jump_loop: bool,
    nominal_speed_mps: f64,
    wander: Option<Wander>,
    start_delay_s: f64,
    /// Unfolded distance travelled (≥ 0).
    travelled_m: f64,
    /// Speed at the time of the last advance, m/s.
    speed_mps: f64,
}

impl ObstaclePath {
    /// The path `cfg` (validated) describes; `seed` is the scenario seed and `index` the
    /// obstacle's index.
    pub fn new(cfg: &PathConfig, seed: u64, index: usize) -> Self {
        let mut vertices = vec![Vector3::from(cfg.start_m)];
        match cfg.kind {
            PathKind::Line => vertices.extend(cfg.end_m.map(Vector3::from)),
            PathKind::Waypoints => vertices.extend(cfg.points_m.iter().map(|p| Vector3::from(*p))),
        }
        let jump_loop = cfg.at_end == PathEnd::Loop && cfg.kind == PathKind::Line;
        if cfg.at_end == PathEnd::Loop && cfg.kind == PathKind::Waypoints {
            vertices.push(vertices[0]);
        }
        let wander = cfg.speed_range_mps.map(|[lo, hi]| {
            let stream = splitmix64(seed ^ SPEED_STREAM) ^ splitmix64(index as u64);
            let mut w = Wander {
                rng: ChaCha8Rng::seed_from_u64(stream),
                min_mps: lo,
                max_mps: hi,
                period_s: cfg.speed_change_period_s.unwrap_or(DEFAULT_SPEED_PERIOD_S),
                seg_start_s: 0.0,
                // The wander starts from the nominal speed, brought into its range.
                from_mps: cfg.speed_mps.clamp(lo, hi),
                to_mps: 0.0,
            };
            w.to_mps = w.draw();
            w
        });
        let mut cumulative_m = vec![0.0];
        for pair in vertices.windows(2) {
            let last = cumulative_m.last().copied().unwrap_or(0.0);
            cumulative_m.push(last + (pair[1] - pair[0]).norm());
        }
        let mut path = Self {
            vertices,
            cumulative_m,
            at_end: cfg.at_end,
            jump_loop,
            nominal_speed_mps: cfg.speed_mps,
            wander,
            start_delay_s: cfg.start_delay_s,
            travelled_m: 0.0,
            speed_mps: 0.0,
        };
        path.speed_mps = path.speed_at(0.0);
        path
    }

    /// Total path length, m (a closed `waypoints` loop includes the leg back to the start).
    pub fn length_m(&self) -> f64 {
        self.cumulative_m.last().copied().unwrap_or(0.0)
    }

    /// Present speed along the path (at the time of the last advance), m/s: 0 before the start
    /// delay and once stopped.
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// Speed along the path at `t_s` given the progress so far, m/s.
    fn speed_at(&self, t_s: f64) -> f64 {
        let moving_s = t_s - self.start_delay_s;
        if moving_s < 0.0 || self.length_m() <= 0.0 || self.stopped() {
            return 0.0;
        }
        match &self.wander {
            Some(w) => w.speed_at(moving_s),
            None => self.nominal_speed_mps,
        }
    }

    fn stopped(&self) -> bool {
        self.at_end == PathEnd::Stop && self.travelled_m >= self.length_m()
    }

    /// Arc length along the path and direction of travel (+1 forward, −1 back) now.
    fn arc(&self) -> (f64, f64) {
        let len = self.length_m();
        if len <= 0.0 {
            return (0.0, 1.0);
        }
        let u = self.travelled_m;
        match self.at_end {
            PathEnd::Stop => (u.min(len), 1.0),
            PathEnd::Loop => (u.rem_euclid(len), 1.0),
            PathEnd::Bounce => {
                let m = u.rem_euclid(2.0 * len);
                if m <= len {
                    (m, 1.0)
                } else {
                    (2.0 * len - m, -1.0)
                }
            }
        }
    }

    /// Segment index and fraction along it at arc length `s`.
    fn locate(&self, s: f64) -> (usize, f64) {
        let n = self.vertices.len() - 1;
        for k in 0..n {
            let (a, b) = (self.cumulative_m[k], self.cumulative_m[k + 1]);
            if s <= b || k + 1 == n {
                let len = b - a;
                let f = if len > 0.0 {
                    ((s - a) / len).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                return (k, f);
            }
        }
        (0, 0.0)
    }

    /// Present position, m.
    pub fn position_m(&self) -> Vector3<f64> {
        if self.vertices.len() < 2 {
            return self
                .vertices
                .first()
                .copied()
                .unwrap_or_else(Vector3::zeros);
        }
        let (s, _) = self.arc();
        let (k, f) = self.locate(s);
        self.vertices[k] + f * (self.vertices[k + 1] - self.vertices[k])
    }

    /// Present velocity, m/s (speed along the present segment's direction of travel).
    pub fn velocity_mps(&self) -> Vector3<f64> {
        let speed = self.speed_mps();
        if speed == 0.0 || self.vertices.len() < 2 {
            return Vector3::zeros();
        }
        let (s, dir) = self.arc();
        let (k, f) = self.locate(s);
        // Going back at a vertex, the segment of travel is the one before it.
        let k = if dir < 0.0 && f == 0.0 && k > 0 {
            k - 1
        } else {
            k
        };
        let seg = self.vertices[k + 1] - self.vertices[k];
        let len = seg.norm();
        if len > 0.0 {
            seg * (dir * speed / len)
        } else {
            Vector3::zeros()
        }
    }

    /// Advance from `t0_s` to `t1_s` (the run's clock). Returns true when the obstacle jumped
    /// (a `line` with `at_end = loop` wrapped round), so the caller teleports the body rather
    /// than sweeping it back.
    pub fn advance(&mut self, t0_s: f64, t1_s: f64) -> bool {
        let jumped = self.travel(t0_s, t1_s);
        self.speed_mps = self.speed_at(t1_s);
        jumped
    }

    fn travel(&mut self, t0_s: f64, t1_s: f64) -> bool {
        let t0 = (t0_s - self.start_delay_s).max(0.0);
        let t1 = (t1_s - self.start_delay_s).max(0.0);
        let len = self.length_m();
        if t1 <= t0 || len <= 0.0 || self.stopped() {
            return false;
        }
        let d = match &mut self.wander {
            Some(w) => w.distance(t0, t1),
            None => self.nominal_speed_mps * (t1 - t0),
        };
        let before = (self.travelled_m / len).floor();
        self.travelled_m += d;
        if self.at_end == PathEnd::Stop {
            self.travelled_m = self.travelled_m.min(len);
        }
        self.jump_loop && (self.travelled_m / len).floor() > before
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(end: PathEnd) -> PathConfig {
        PathConfig {
            kind: PathKind::Line,
            start_m: [0.0, 0.0, 0.0],
            end_m: Some([1.0, 0.0, 0.0]),
            points_m: vec![],
            speed_mps: 0.1,
            speed_range_mps: None,
            speed_change_period_s: None,
            start_delay_s: 0.0,
            at_end: end,
        }
    }

    #[test]
    fn closed_waypoint_loop_is_continuous() {
        let mut cfg = line(PathEnd::Loop);
        cfg.kind = PathKind::Waypoints;
        cfg.end_m = None;
        cfg.points_m = vec![[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]];
        let mut p = ObstaclePath::new(&cfg, 1, 0);
        assert!((p.length_m() - (2.0 + 2f64.sqrt())).abs() < 1e-12);
        let mut last = p.position_m();
        for k in 0..10_000 {
            assert!(!p.advance(k as f64 * 0.01, (k + 1) as f64 * 0.01));
            let now = p.position_m();
            assert!((now - last).norm() <= 0.1 * 0.01 + 1e-12);
            last = now;
        }
    }

    #[test]
    fn line_loop_jumps_back() {
        let mut p = ObstaclePath::new(&line(PathEnd::Loop), 1, 0);
        let mut jumps = 0;
        for k in 0..2500 {
            if p.advance(k as f64 * 0.01, (k + 1) as f64 * 0.01) {
                jumps += 1;
            }
        }
        assert_eq!(jumps, 2);
        assert!((p.position_m().x - 0.5).abs() < 1e-9);
    }

    #[test]
    fn bounce_velocity_reverses() {
        let mut p = ObstaclePath::new(&line(PathEnd::Bounce), 1, 0);
        for k in 0..1500 {
            p.advance(k as f64 * 0.01, (k + 1) as f64 * 0.01);
        }
        assert!((p.position_m().x - 0.5).abs() < 1e-9);
        assert!((p.velocity_mps().x + 0.1).abs() < 1e-12);
    }
}
