//! Hydrodynamics of one robot (SPEC §2, paper eq 4, 6, 9), independent of rapier.
//!
//! The plant is (M + M_a) v̇ + D_l v_r + D_nl |v_r| v_r = τ + (B − W), with v_r = v − v_current
//! the velocity relative to the water, per axis in the body frame (Fossen's diagonal damping:
//! the quadratic term of axis k is D_nl,k |v_r,k| v_r,k), and the yaw equivalent
//! I_z ṙ + d_l r + d_nl |r| r = τ_z (the water does not rotate: the yaw damping acts on r itself).
//!
//! Damping is applied *implicitly*: linearised backward Euler about the present |v_r|. With
//! g = D_l + D_nl |v_r,n| frozen over the step, the end-of-step velocity solves
//! m (v_{n+1} − v_n) = dt (f − g (v_{n+1} − c)), i.e.
//! v_{n+1} = (m v_n + dt f + dt g c) / (m + dt g), and the force handed to the rigid-body
//! integrator is f − g (v_{n+1} − c), which yields exactly that v_{n+1} under
//! v_{n+1} = v_n + dt F / m. An explicit force (−g v_n) at dt = 0.01 s is ~1.5 % off the closed form
//! of a coasting body; this scheme is stable for any dt and its fixed point is the exact terminal
//! velocity (g(v) v = f). The measured error table is in [`crate::world`].

use nalgebra::Vector3;

use crate::scenario::PlantConfig;

/// Standard gravity, m/s².
pub const GRAVITY_MPS2: f64 = 9.81;

/// Hydrodynamic parameters of one robot, derived from its [`PlantConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hydro {
    /// Dry mass m, kg.
    pub mass_kg: f64,
    /// Effective mass m + m_a per body axis, kg.
    pub effective_mass_kg: [f64; 3],
    /// Yaw inertia I_z, kg m².
    pub yaw_inertia_kgm2: f64,
    /// Linear damping D_l per body axis, N s/m.
    pub linear_damping_nspm: [f64; 3],
    /// Quadratic damping D_nl per body axis, N s²/m².
    pub quadratic_damping_ns2pm2: [f64; 3],
    /// Linear yaw damping, N m s.
    pub yaw_linear_damping_nms: f64,
    /// Quadratic yaw damping, N m s².
    pub yaw_quadratic_damping_nms2: f64,
    /// Buoyancy minus weight, N (positive: the robot rises).
    pub buoyancy_offset_n: f64,
}

impl Hydro {
    /// The hydrodynamic parameters of `plant`.
    pub fn from_plant(plant: &PlantConfig) -> Self {
        let m = plant.mass_kg;
        Self {
            mass_kg: m,
            effective_mass_kg: [
                m + plant.added_mass_kg[0],
                m + plant.added_mass_kg[1],
                m + plant.added_mass_kg[2],
            ],
            yaw_inertia_kgm2: plant.yaw_inertia_kgm2,
            linear_damping_nspm: plant.linear_damping_nspm,
            quadratic_damping_ns2pm2: plant.quadratic_damping_ns2pm2,
            yaw_linear_damping_nms: plant.yaw_linear_damping_nms,
            yaw_quadratic_damping_nms2: plant.yaw_quadratic_damping_nms2,
            buoyancy_offset_n: plant.buoyancy_offset_n,
        }
    }

    /// Weight W = m g of the dry mass, N.
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * GRAVITY_MPS2
    }

    /// Buoyancy B = W + offset, N.
    pub fn buoyancy_n(&self) -> f64 {
        self.weight_n() + self.buoyancy_offset_n
    }

    /// Net vertical hydrostatic force B − W, N (exactly 0 for a neutral robot).
    pub fn net_buoyancy_n(&self) -> f64 {
        self.buoyancy_n() - self.weight_n()
    }

    /// Implicit damping force in the body frame, N, for one step of `dt_s`.
    ///
    /// `v_body_mps`: the body velocity now; `current_body_mps`: the water velocity; `force_body_n`:
    /// every other force (actuation, B − W). Per axis, the effective mass is m + m_a,k.
    pub fn implicit_damping_body_n(
        &self,
        v_body_mps: &Vector3<f64>,
        current_body_mps: &Vector3<f64>,
        force_body_n: &Vector3<f64>,
        dt_s: f64,
    ) -> Vector3<f64> {
        Vector3::from_fn(|k, _| {
            implicit_damping_1d(
                self.effective_mass_kg[k],
                v_body_mps[k],
                current_body_mps[k],
                force_body_n[k],
                self.linear_damping_nspm[k],
                self.quadratic_damping_ns2pm2[k],
                dt_s,
            )
        })
    }

    /// Implicit yaw damping torque, N m, for one step of `dt_s` given the yaw rate now and the
    /// other yaw torque.
    pub fn implicit_yaw_damping_nm(&self, yaw_rate_radps: f64, torque_nm: f64, dt_s: f64) -> f64 {
        implicit_damping_1d(
            self.yaw_inertia_kgm2,
            yaw_rate_radps,
            0.0,
            torque_nm,
            self.yaw_linear_damping_nms,
            self.yaw_quadratic_damping_nms2,
            dt_s,
        )
    }
}

/// One axis of the linearised backward-Euler damping: the damping force that takes a body of mass
/// `mass` from velocity `v` to the implicit end-of-step velocity under the other force `force`, in a
/// current `current`, with damping `lin` + `quad` |v − current| frozen over `dt_s`.
pub fn implicit_damping_1d(
    mass: f64,
    v: f64,
    current: f64,
    force: f64,
    lin: f64,
    quad: f64,
    dt_s: f64,
) -> f64 {
    let gain = lin + quad * (v - current).abs();
    let v_next = (mass * v + dt_s * force + dt_s * gain * current) / (mass + dt_s * gain);
    -gain * (v_next - current)
}

/// Closed-form stopping distance of m v̇ = −b v − c v|v| from `v0` > 0: (m/c) ln(1 + c v0 / b), m
/// (the limit m v0 / b when c = 0).
pub fn stopping_distance_m(mass_kg: f64, lin: f64, quad: f64, v0_mps: f64) -> f64 {
    if quad <= 0.0 {
        mass_kg * v0_mps / lin
    } else {
        mass_kg / quad * (1.0 + quad * v0_mps / lin).ln()
    }
}

/// Terminal speed under a constant thrust `force` ≥ 0: the positive root of b v + c v² = F, m/s.
pub fn terminal_speed_mps(lin: f64, quad: f64, force_n: f64) -> f64 {
    if quad <= 0.0 {
        force_n / lin
    } else {
        (-lin + (lin * lin + 4.0 * quad * force_n).sqrt()) / (2.0 * quad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integrate v with the implicit force and symplectic position; compare with the closed form.
    fn coast(dt_s: f64, v0: f64) -> f64 {
        let (m, b, c) = (10.0, 2.0, 18.0);
        let (mut v, mut x) = (v0, 0.0);
        while v > 1e-6 {
            let f = implicit_damping_1d(m, v, 0.0, 0.0, b, c, dt_s);
            v += dt_s * f / m;
            x += dt_s * v;
        }
        x + m * v / b
    }

    #[test]
    fn implicit_coast_matches_closed_form() {
        let exact = stopping_distance_m(10.0, 2.0, 18.0, 0.5);
        let got = coast(0.005, 0.5);
        assert!((got - exact).abs() / exact < 2e-3, "{got} vs {exact}");
    }

    #[test]
    fn implicit_fixed_point_is_terminal_speed() {
        let (m, b, c, f) = (10.0, 2.0, 18.0, 1.0);
        let vt = terminal_speed_mps(b, c, f);
        let d = implicit_damping_1d(m, vt, 0.0, f, b, c, 0.01);
        assert!((d + f).abs() < 1e-12);
        assert!((b * vt + c * vt * vt - f).abs() < 1e-12);
    }

    #[test]
    fn damping_acts_on_relative_velocity() {
        // A body moving with the water feels no damping.
        let d = implicit_damping_1d(10.0, 0.3, 0.3, 0.0, 2.0, 18.0, 0.005);
        assert!(d.abs() < 1e-14);
        // A body at rest in a current is pushed along it.
        let d = implicit_damping_1d(10.0, 0.0, 0.3, 0.0, 2.0, 18.0, 0.005);
        assert!(d > 0.0);
    }

    #[test]
    fn neutral_buoyancy_is_exactly_zero() {
        let h = Hydro::from_plant(&PlantConfig::default());
        assert_eq!(h.net_buoyancy_n(), 0.0);
        assert!((h.buoyancy_n() - 6.5 * GRAVITY_MPS2).abs() < 1e-12);
    }
}
