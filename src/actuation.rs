//! Actuation: turns a controller's [`Command`] into the wrench applied to the plant, every physics
//! step (SPEC §2).
//!
//! - `direct`: the world-frame command saturated per world axis to `[force_min_n, force_max_n]`,
//!   the yaw torque to ±`torque_max_nm`, then a first-order lag.
//! - `x_jets`: the X-shaped vector drive of four water-jets (Fig 1, Fig 4). Jet k sits at body angle
//!   φ_k = 45° + 90° k on an arm `jet_arm_m`; its thrust on the robot points along the inward
//!   radial turned by −(−1)^k · `jet_cant_deg` (jets 0 and 2 clockwise, 1 and 3 anticlockwise), so
//!   equal thrusts cancel in force and in torque, and a cant towards 90° gives surge (body x)
//!   authority. The 3×4 allocation matrix B maps thrusts to (F_x, F_y, τ_z) in the body frame;
//!   its rows are orthogonal and its null space is (1, 1, 1, 1). A command (rotated into the body
//!   frame by −yaw) is allocated by the pseudo-inverse about the base thrust, then shifted along
//!   the null space to centre it in the jets' box [max(0, base − bound), base + bound]: the command
//!   is reproduced exactly whenever any thrust set in the box can produce it. Otherwise the
//!   increments are scaled down uniformly (the wrench keeps its direction) and the step is
//!   reported as saturated. Each jet then goes through the lag.
//!   Cant 0° gives no yaw authority and cant 45° no sway authority (all jets along ±x); the
//!   pseudo-inverse then drops the missing component and reports saturation.
//!   The vertical force comes from the legs tilting all four jets out of the horizontal plane
//!   together by θ, |θ| ≤ `jet_tilt_max_deg` (the paper's legs "freely adjust the angle of the
//!   water-jet stream", §2.2): jet k's thrust t_k then pushes t_k cos θ along its horizontal
//!   direction and t_k sin θ up, so the drive makes (cos θ · B t, sin θ · Σ t). The allocation
//!   solves for θ and t together (a short fixed point: θ from the thrusts' sum, the horizontal
//!   wrench divided by cos θ); a vertical command beyond the tilt bound is cut and reported as
//!   saturated. The tilt goes through the same lag as the thrusts. Uneven thrusts on tilted
//!   jets would also roll and pitch the robot; the body's roll and pitch are locked (SPEC §2),
//!   so that torque is not modelled. `jet_tilt_max_deg = 0` gives no vertical authority: the z
//!   command is then ignored (not reported as saturation), as a planar drive would.
//!
//! The lag is discretised exactly for a command held over the step (zero-order hold):
//! y ← y + (1 − e^(−dt/lag)) (u − y); `lag_s = 0` passes the command through.

use nalgebra::{Matrix3x4, Vector3, Vector4};

use crate::control::Command;
use crate::math::rotate_z;
use crate::scenario::{ActuationConfig, ActuationKind};

/// The wrench actually applied at one physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// Force in the world frame, N.
    pub force_world_n: Vector3<f64>,
    /// Yaw torque, N m.
    pub torque_z_nm: f64,
    /// True when the command could not be met (a bound or the allocation clipped it).
    pub saturated: bool,
    /// `x_jets`: the four jets' thrusts after the lag, N (`None` for `direct`).
    pub jet_thrusts_n: Option<[f64; 4]>,
    /// `x_jets`: the jets' common tilt out of the horizontal plane after the lag, rad
    /// (`None` for `direct`).
    pub jet_tilt_rad: Option<f64>,
}

/// The command box an actuation produces without saturating: a bound per world axis on the
/// force and a symmetric bound on the yaw torque. It bounds what an outside agent may command
/// (the action space of the Python package's Gymnasium environment).
///
/// - `direct`: its `force_min_n` / `force_max_n` and `torque_max_nm`.
/// - `x_jets`: a horizontal force of up to `r` N in any direction, at any yaw, with no torque:
///   along a unit direction u the jets' increments about the base thrust are P·u times the
///   force (P the allocation's pseudo-inverse, see [`Actuator::allocate`]), which spread over
///   the width of P's rows in u, so `r` is the jets' box width [max(0, base − bound), base +
///   bound] over the largest distance between two of those rows; a torque alone up to the
///   largest the jets make; no vertical force. A command that combines axes inside the box may
///   still saturate (it is then scaled down along its direction). Vertically, ± the jets' base
///   thrusts' sum times the sine of `jet_tilt_max_deg` (0 with no tilt).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandLimits {
    /// Lower force bound per world axis, N.
    pub force_min_n: [f64; 3],
    /// Upper force bound per world axis, N.
    pub force_max_n: [f64; 3],
    /// Yaw torque bound (symmetric), N m.
    pub torque_max_nm: f64,
}

impl CommandLimits {
    /// The limits of the actuation `cfg` describes.
    pub fn of(cfg: &ActuationConfig) -> Self {
        match cfg.kind {
            ActuationKind::Direct => Self {
                force_min_n: cfg.force_min_n,
                force_max_n: cfg.force_max_n,
                torque_max_nm: cfg.torque_max_nm.abs(),
            },
            ActuationKind::XJets => {
                let actuator = Actuator::new(cfg);
                let (lo, hi) = actuator.increment_box();
                // Along a unit direction u the increments P·u spread over the width of the
                // rows of P in u; the widest direction is that of the two rows farthest apart.
                let row = |k: usize| {
                    Vector3::new(
                        actuator.alloc_pinv[(k, 0)],
                        actuator.alloc_pinv[(k, 1)],
                        0.0,
                    )
                };
                let diameter = (0..4)
                    .flat_map(|k| (k + 1..4).map(move |l| (row(k) - row(l)).norm()))
                    .fold(0.0, f64::max);
                // A direction outside the allocation's range cannot be produced at all.
                let reproduced = |u: Vector3<f64>| {
                    (actuator.alloc * (actuator.alloc_pinv * u) - u).norm() < ALLOC_TOL
                };
                let force_n = if reproduced(Vector3::x()) && reproduced(Vector3::y()) {
                    (hi - lo) / diameter
                } else {
                    0.0
                };
                let torque = actuator.alloc_pinv * Vector3::z();
                let torque_spread = torque.max() - torque.min();
                // A vertical command alone leaves every jet at its base thrust.
                let vertical_n = 4.0 * cfg.base_thrust_n * actuator.tilt_max_sin();
                Self {
                    force_min_n: [-force_n, -force_n, -vertical_n],
                    force_max_n: [force_n, force_n, vertical_n],
                    torque_max_nm: if reproduced(Vector3::z()) {
                        (hi - lo) / torque_spread
                    } else {
                        0.0
                    },
                }
            }
        }
    }
}

/// The actuator of one robot, with its lag state.
#[derive(Debug, Clone)]
pub struct Actuator {
    cfg: ActuationConfig,
    /// `direct`: lagged world force and yaw torque.
    force_n: Vector3<f64>,
    torque_nm: f64,
    /// `x_jets`: allocation matrix, its pseudo-inverse, lagged jet thrusts and tilt.
    alloc: Matrix3x4<f64>,
    alloc_pinv: nalgebra::Matrix4x3<f64>,
    jets_n: Vector4<f64>,
    tilt_rad: f64,
}

/// Iterations of the tilt allocation's fixed point (it converges to 1e-12 in 2–3 here: the
/// thrusts' sum moves by a fraction of cos θ's tiny change).
const TILT_ITERATIONS: usize = 6;

/// Relative tolerance under which an allocated wrench counts as the commanded one.
const ALLOC_TOL: f64 = 1e-9;

/// Body angle of jet k, rad.
pub fn jet_angle_rad(k: usize) -> f64 {
    (45.0 + 90.0 * k as f64).to_radians()
}

/// The 3×4 allocation matrix of an X drive: column k is (d_x, d_y, (p × d)_z) of jet k in the
/// body frame, for unit thrust.
pub fn allocation_matrix(jet_arm_m: f64, jet_cant_deg: f64) -> Matrix3x4<f64> {
    let cant = jet_cant_deg.to_radians();
    Matrix3x4::from_fn(|row, k| {
        let phi = jet_angle_rad(k);
        let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
        let dir = phi + std::f64::consts::PI + sign * cant;
        let (d, p) = (
            [dir.cos(), dir.sin()],
            [jet_arm_m * phi.cos(), jet_arm_m * phi.sin()],
        );
        match row {
            0 => d[0],
            1 => d[1],
            _ => p[0] * d[1] - p[1] * d[0],
        }
    })
}

/// Lag factor 1 − e^(−dt/lag) (1 when there is no lag).
fn lag_factor(lag_s: f64, dt_s: f64) -> f64 {
    if lag_s > 0.0 {
        1.0 - (-dt_s / lag_s).exp()
    } else {
        1.0
    }
}

impl Actuator {
    /// A new actuator at rest: `direct` starts at zero force, `x_jets` with every jet at its base thrust.
    pub fn new(cfg: &ActuationConfig) -> Self {
        let alloc = allocation_matrix(cfg.jet_arm_m, cfg.jet_cant_deg);
        // B has orthogonal rows; the SVD pseudo-inverse also covers the degenerate cants.
        let alloc_pinv = alloc
            .pseudo_inverse(1e-9)
            .unwrap_or_else(|_| nalgebra::Matrix4x3::zeros());
        Self {
            cfg: cfg.clone(),
            force_n: Vector3::zeros(),
            torque_nm: 0.0,
            alloc,
            alloc_pinv,
            jets_n: Vector4::repeat(cfg.base_thrust_n),
            tilt_rad: 0.0,
        }
    }

    /// The sine of the largest tilt of the jets.
    fn tilt_max_sin(&self) -> f64 {
        self.cfg.jet_tilt_max_deg.to_radians().sin()
    }

    /// `x_jets`: the jets' common tilt now (after the lag), rad; `None` for `direct`.
    pub fn jet_tilt_rad(&self) -> Option<f64> {
        (self.cfg.kind == ActuationKind::XJets).then_some(self.tilt_rad)
    }

    /// `x_jets`: the four jets' thrusts now (after the lag), N; `None` for `direct`.
    pub fn jet_thrusts_n(&self) -> Option<[f64; 4]> {
        (self.cfg.kind == ActuationKind::XJets).then(|| {
            [
                self.jets_n[0],
                self.jets_n[1],
                self.jets_n[2],
                self.jets_n[3],
            ]
        })
    }

    /// The allocation matrix (`x_jets`), thrusts → body (F_x, F_y, τ_z).
    pub fn allocation(&self) -> &Matrix3x4<f64> {
        &self.alloc
    }

    /// The box each jet's thrust increment about the base thrust must stay in, N.
    fn increment_box(&self) -> (f64, f64) {
        let base = self.cfg.base_thrust_n;
        (
            (base - self.cfg.jet_bound_n).max(0.0) - base,
            self.cfg.jet_bound_n,
        )
    }

    /// The jets' thrust targets for a body-frame wrench `(f_x, f_y, τ_z)` before the lag, and
    /// whether the wrench had to be cut.
    pub fn allocate(&self, wrench_body: &Vector3<f64>) -> ([f64; 4], bool) {
        let base = self.cfg.base_thrust_n;
        let (lo, hi) = self.increment_box();
        let mut delta = self.alloc_pinv * wrench_body;
        // Components of the command outside B's range cannot be produced at all.
        let reproduced = self.alloc * delta;
        let scale = wrench_body.norm().max(1e-12);
        let mut saturated = (reproduced - wrench_body).norm() > ALLOC_TOL * scale.max(1.0);
        let spread = delta.max() - delta.min();
        if spread > hi - lo {
            saturated = true;
            let k = if spread > 0.0 {
                (hi - lo) / spread
            } else {
                0.0
            };
            delta *= k;
        }
        // Null-space shift that centres the increments in the box.
        let shift = 0.5 * (lo + hi) - 0.5 * (delta.max() + delta.min());
        let mut out = [0.0; 4];
        for (k, o) in out.iter_mut().enumerate() {
            *o = (base + delta[k] + shift).clamp(base + lo, base + hi);
        }
        (out, saturated)
    }

    /// The jets' thrust targets and tilt (rad) for a body-frame horizontal wrench `(f_x, f_y,
    /// τ_z)` and a vertical force `f_z`, and whether the command had to be cut.
    pub fn allocate_tilted(&self, wrench_body: &Vector3<f64>, f_z: f64) -> ([f64; 4], f64, bool) {
        let sin_max = self.tilt_max_sin();
        let (mut thrusts, mut saturated) = self.allocate(wrench_body);
        if sin_max <= 0.0 {
            return (thrusts, 0.0, saturated);
        }
        let mut sin_tilt = 0.0;
        let mut cut = false;
        for _ in 0..TILT_ITERATIONS {
            let sum: f64 = thrusts.iter().sum();
            let wanted = if sum > 0.0 { f_z / sum } else { 0.0 };
            let next = wanted.clamp(-sin_max, sin_max);
            cut = next != wanted;
            let converged = (next - sin_tilt).abs() < 1e-12;
            sin_tilt = next;
            // The horizontal wrench comes at cos θ of the thrusts: ask the jets for more.
            let cos_tilt = (1.0 - sin_tilt * sin_tilt).sqrt();
            (thrusts, saturated) = self.allocate(&(wrench_body / cos_tilt));
            if converged {
                break;
            }
        }
        (thrusts, sin_tilt.asin(), saturated || cut)
    }

    /// One physics step of `dt_s`: the wrench produced for `command` (world frame) at yaw `yaw_rad`.
    pub fn actuate(&mut self, command: &Command, yaw_rad: f64, dt_s: f64) -> Actuation {
        let alpha = lag_factor(self.cfg.lag_s, dt_s);
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let cmd_force = command.force_n.map(finite);
        let cmd_torque = finite(command.torque_z_nm);
        match self.cfg.kind {
            ActuationKind::Direct => {
                let mut saturated = false;
                let target = Vector3::from_fn(|k, _| {
                    let lo = self.cfg.force_min_n[k];
                    let hi = self.cfg.force_max_n[k].max(lo);
                    let v = cmd_force[k].clamp(lo, hi);
                    saturated |= v != cmd_force[k];
                    v
                });
                let tmax = self.cfg.torque_max_nm.abs();
                let torque = cmd_torque.clamp(-tmax, tmax);
                saturated |= torque != cmd_torque;
                self.force_n += alpha * (target - self.force_n);
                self.torque_nm += alpha * (torque - self.torque_nm);
                Actuation {
                    force_world_n: self.force_n,
                    torque_z_nm: self.torque_nm,
                    saturated,
                    jet_thrusts_n: None,
                    jet_tilt_rad: None,
                }
            }
            ActuationKind::XJets => {
                let body = rotate_z(&cmd_force, -yaw_rad);
                let (target, tilt_rad, saturated) =
                    self.allocate_tilted(&Vector3::new(body.x, body.y, cmd_torque), cmd_force.z);
                for (jet, t) in self.jets_n.iter_mut().zip(target) {
                    *jet += alpha * (t - *jet);
                }
                self.tilt_rad += alpha * (tilt_rad - self.tilt_rad);
                let wrench = self.alloc * self.jets_n * self.tilt_rad.cos();
                let f_z = self.jets_n.sum() * self.tilt_rad.sin();
                let force_world = rotate_z(&Vector3::new(wrench.x, wrench.y, f_z), yaw_rad);
                Actuation {
                    force_world_n: force_world,
                    torque_z_nm: wrench.z,
                    saturated,
                    jet_thrusts_n: self.jet_thrusts_n(),
                    jet_tilt_rad: self.jet_tilt_rad(),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jets(cant: f64) -> ActuationConfig {
        ActuationConfig {
            kind: ActuationKind::XJets,
            lag_s: 0.0,
            jet_cant_deg: cant,
            ..ActuationConfig::default()
        }
    }

    #[test]
    fn x_jets_produce_any_command_inside_their_limits_and_not_beyond() {
        let cfg = ActuationConfig {
            lag_s: 0.0,
            ..jets(15.0)
        };
        let limits = CommandLimits::of(&cfg);
        let r = limits.force_max_n[0];
        assert!(r > 0.1 && limits.force_min_n[0] == -r && limits.force_max_n[1] == r);
        // Vertically: every jet at base, tilted by the largest tilt.
        let vertical = 4.0 * 1.7 * 10f64.to_radians().sin();
        assert!((limits.force_max_n[2] - vertical).abs() < 1e-12);
        assert_eq!(limits.force_min_n[2], -limits.force_max_n[2]);
        let a = Actuator::new(&cfg);
        let mut worst = (f64::INFINITY, 0.0);
        for i in 0..360 {
            let dir = (i as f64).to_radians();
            let body = Vector3::new(dir.cos(), dir.sin(), 0.0);
            let (_, sat) = a.allocate(&(body * (r * 0.999)));
            assert!(!sat, "{r} N along {i} deg saturates");
            let s = {
                let d = a.alloc_pinv * body;
                0.8 / (d.max() - d.min())
            };
            if s < worst.0 {
                worst = (s, dir);
            }
        }
        // The bound is the tightest direction's reach: just beyond it, the jets saturate there.
        assert!((worst.0 - r).abs() < 1e-3 * r, "{worst:?} vs {r}");
        let exact_worst = Vector3::new(worst.1.cos(), worst.1.sin(), 0.0);
        assert!(a.allocate(&(exact_worst * (r * 1.01))).1);
        let t = limits.torque_max_nm;
        assert!(!a.allocate(&Vector3::new(0.0, 0.0, t * 0.999)).1);
        assert!(a.allocate(&Vector3::new(0.0, 0.0, t * 1.01)).1);
        // No sway authority at 45 deg, no yaw authority at 0 deg: those bounds are zero.
        assert_eq!(CommandLimits::of(&jets(45.0)).force_max_n[0], 0.0);
        assert_eq!(CommandLimits::of(&jets(0.0)).torque_max_nm, 0.0);
    }

    #[test]
    fn tilted_jets_make_the_commanded_vertical_force_and_keep_the_horizontal_one() {
        let mut a = Actuator::new(&jets(15.0));
        let sum_n: f64 = 4.0 * 1.7;
        // A vertical force alone: every jet stays at base and tilts by asin(f_z / Σ t).
        let up = Command {
            force_n: Vector3::new(0.0, 0.0, 0.5),
            torque_z_nm: 0.0,
        };
        let out = a.actuate(&up, 0.7, 0.005);
        assert!(!out.saturated);
        assert!((out.force_world_n - up.force_n).norm() < 1e-12, "{out:?}");
        assert!((out.jet_tilt_rad.unwrap() - (0.5 / sum_n).asin()).abs() < 1e-12);
        for t in out.jet_thrusts_n.unwrap() {
            assert!((t - 1.7).abs() < 1e-12);
        }
        // Horizontal, torque and vertical together: all three reproduced.
        let both = Command {
            force_n: Vector3::new(0.3, -0.2, -0.6),
            torque_z_nm: 0.01,
        };
        let out = a.actuate(&both, -1.2, 0.005);
        assert!(!out.saturated);
        assert!((out.force_world_n - both.force_n).norm() < 1e-9, "{out:?}");
        assert!((out.torque_z_nm - both.torque_z_nm).abs() < 1e-9);
        // Beyond the tilt bound: cut to Σ t · sin(10°) and reported.
        let deep = Command {
            force_n: Vector3::new(0.0, 0.0, -2.0),
            torque_z_nm: 0.0,
        };
        let out = a.actuate(&deep, 0.0, 0.005);
        assert!(out.saturated);
        assert!((out.force_world_n.z + sum_n * 10f64.to_radians().sin()).abs() < 1e-12);
        // No tilt: no vertical force, and a planar drive's ignored z is no saturation.
        let mut flat = Actuator::new(&ActuationConfig {
            jet_tilt_max_deg: 0.0,
            ..jets(15.0)
        });
        let out = flat.actuate(&up, 0.0, 0.005);
        assert!(!out.saturated);
        assert_eq!(out.force_world_n.z, 0.0);
        assert_eq!(
            CommandLimits::of(&ActuationConfig {
                jet_tilt_max_deg: 0.0,
                ..jets(15.0)
            })
            .force_max_n[2],
            0.0
        );
    }

    #[test]
    fn the_tilt_lags_like_the_thrusts() {
        let cfg = ActuationConfig {
            lag_s: 0.1,
            ..jets(15.0)
        };
        let mut a = Actuator::new(&cfg);
        let up = Command {
            force_n: Vector3::new(0.0, 0.0, 0.5),
            torque_z_nm: 0.0,
        };
        let target = (0.5f64 / 6.8).asin();
        let out = a.actuate(&up, 0.0, 0.01);
        let expected = target * (1.0 - (-0.1f64).exp());
        assert!((out.jet_tilt_rad.unwrap() - expected).abs() < 1e-12);
        assert!((out.force_world_n.z - 6.8 * expected.sin()).abs() < 1e-12);
    }

    #[test]
    fn direct_limits_are_its_bounds() {
        let cfg = ActuationConfig::default();
        let limits = CommandLimits::of(&cfg);
        assert_eq!(limits.force_min_n, cfg.force_min_n);
        assert_eq!(limits.force_max_n, cfg.force_max_n);
        assert_eq!(limits.torque_max_nm, cfg.torque_max_nm);
    }

    #[test]
    fn rows_are_orthogonal_and_base_is_null() {
        let b = allocation_matrix(0.15, 15.0);
        let bbt = b * b.transpose();
        for i in 0..3 {
            for j in 0..3 {
                if i != j {
                    assert!(bbt[(i, j)].abs() < 1e-12);
                }
            }
        }
        assert!((b * Vector4::repeat(1.7)).norm() < 1e-12);
    }

    #[test]
    fn cant_45_has_no_sway_authority() {
        let a = Actuator::new(&jets(45.0));
        let (t, sat) = a.allocate(&Vector3::new(0.0, 0.3, 0.0));
        assert!(sat);
        let w = a.allocation() * Vector4::from(t);
        assert!(w.y.abs() < 1e-12);
        let (_, sat) = a.allocate(&Vector3::new(0.5, 0.0, 0.02));
        assert!(!sat);
    }

    #[test]
    fn x_jets_rotate_command_into_body_frame() {
        let mut a = Actuator::new(&jets(15.0));
        let cmd = Command {
            force_n: Vector3::new(0.0, 0.5, 0.0),
            torque_z_nm: 0.0,
        };
        let out = a.actuate(&cmd, std::f64::consts::FRAC_PI_2, 0.005);
        assert!(!out.saturated);
        assert!((out.force_world_n - cmd.force_n).norm() < 1e-12);
    }

    #[test]
    fn direct_saturates_per_axis() {
        let cfg = ActuationConfig {
            lag_s: 0.0,
            ..ActuationConfig::default()
        };
        let mut a = Actuator::new(&cfg);
        let out = a.actuate(
            &Command {
                force_n: Vector3::new(3.0, -0.5, -9.0),
                torque_z_nm: 1.0,
            },
            0.3,
            0.005,
        );
        assert!(out.saturated);
        assert_eq!(out.force_world_n, Vector3::new(1.5, -0.5, -1.5));
        assert_eq!(out.torque_z_nm, 0.2);
    }
}
