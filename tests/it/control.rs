//! The MPC family: prediction, QP bounds, VO geometry, fallbacks and closed-loop sanity.

use nalgebra::Vector3;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use shoal::control::model::{AxisModel, AxisPrediction, AxisState};
use shoal::control::qp::VoRow;
use shoal::control::vo::{self, VoGeometry};
use shoal::control::{
    build_controller, BodyEstimate, ControlInput, ControlStatus, Controller, MpcController,
    MpcStepInfo, MpcVariant, QpForm, ReferenceHorizon, RobotEstimate,
};
use shoal::scenario::{ControllerConfig, ControllerKind, OffsetFree, PlantConfig, VoForm};

const T_S: f64 = 0.1;

fn cfg(kind: ControllerKind) -> ControllerConfig {
    ControllerConfig {
        kind,
        ..ControllerConfig::default()
    }
}

fn variant_of(kind: ControllerKind) -> MpcVariant {
    match kind {
        ControllerKind::Mpc => MpcVariant::Mpc,
        ControllerKind::Ampc => MpcVariant::Ampc,
        ControllerKind::MoacAmpc => MpcVariant::MoacAmpc,
        ControllerKind::RsAmpc => MpcVariant::RsAmpc,
        ControllerKind::Pd => panic!("not an MPC"),
    }
}

/// A robot simulated with the nonlinear model m v̇ = τ − D_l v − D_nl |v| v (no physics
/// engine), `substeps` Euler steps per control period.
struct ToyRobot {
    p: Vector3<f64>,
    v: Vector3<f64>,
    tau: Vector3<f64>,
    mass_kg: f64,
}

impl ToyRobot {
    fn new(p: Vector3<f64>, mass_kg: f64) -> Self {
        Self {
            p,
            v: Vector3::zeros(),
            tau: Vector3::zeros(),
            mass_kg,
        }
    }
    fn advance(&mut self, force: Vector3<f64>, substeps: usize) {
        self.tau = force;
        let dl = Vector3::new(2.0, 2.0, 3.0);
        let dnl = Vector3::new(18.0, 18.0, 30.0);
        let h = T_S / substeps as f64;
        for _ in 0..substeps {
            let drag =
                dl.component_mul(&self.v) + dnl.component_mul(&self.v.abs()).component_mul(&self.v);
            self.p += h * self.v;
            self.v += h * (force - drag) / self.mass_kg;
        }
    }
    fn estimate(&self) -> RobotEstimate {
        RobotEstimate {
            position_m: self.p,
            velocity_mps: self.v,
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        }
    }
}

/// The reference of a point moving from `start` at `vel` (held at `end_t_s`), over `np`.
fn line_reference(
    start: Vector3<f64>,
    vel: Vector3<f64>,
    t_s: f64,
    end_t_s: f64,
    np: usize,
) -> ReferenceHorizon {
    let mut r = ReferenceHorizon::default();
    for k in 0..=np {
        let t = (t_s + k as f64 * T_S).min(end_t_s);
        r.position_m.push(start + vel * t);
        r.velocity_mps.push(if t_s + k as f64 * T_S < end_t_s {
            vel
        } else {
            Vector3::zeros()
        });
    }
    r
}

fn input<'a>(
    t_s: f64,
    robot: &'a RobotEstimate,
    reference: &'a ReferenceHorizon,
    neighbours: &'a [BodyEstimate],
    last: Vector3<f64>,
) -> ControlInput<'a> {
    ControlInput {
        t_s,
        period_s: T_S,
        robot,
        avoidance_radius_m: 0.3,
        reference,
        neighbours,
        last_force_n: last,
    }
}

// ---------------------------------------------------------------- prediction

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Y = Ψ ξ₀ + Γ + Θ ΔU equals the step-by-step simulation of the same linear model.
    #[test]
    fn condensed_prediction_matches_simulation(
        v0 in -0.5f64..0.5,
        p0 in -3.0f64..3.0,
        u0 in -1.5f64..1.5,
        np in 1usize..40,
        nc_frac in 0.0f64..1.0,
        seed in any::<u64>(),
        period in 0.02f64..0.3,
    ) {
        let nc = 1 + ((np - 1) as f64 * nc_frac) as usize;
        let model = AxisModel::linearised(6.5, 2.0, 18.0, v0, period);
        let pred = AxisPrediction::new(
            model,
            AxisState { position_m: p0, velocity_mps: v0, last_force_n: u0 },
            np,
            nc,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let du: Vec<f64> = (0..nc).map(|_| rng.random_range(-0.3..0.3)).collect();
        let (p_c, v_c) = pred.predict(&du);
        let (p_s, v_s) = pred.simulate(&du);
        // The same through Ψ, Γ and Θ as matrices.
        let x0 = nalgebra::DVector::from_vec(vec![p0, v0, u0]);
        let dv = nalgebra::DVector::from_vec(du.clone());
        let p_m = &pred.psi_position * &x0 + &pred.theta_position * &dv;
        let v_m = &pred.psi_velocity * &x0 + &pred.theta_velocity * &dv;
        for j in 0..np {
            prop_assert!((p_c[j] - p_s[j]).abs() <= 1e-9, "p[{}] {} vs {}", j, p_c[j], p_s[j]);
            prop_assert!((v_c[j] - v_s[j]).abs() <= 1e-9, "v[{}] {} vs {}", j, v_c[j], v_s[j]);
            prop_assert!((p_m[j] + pred.affine_position_m[j] - p_s[j]).abs() <= 1e-9);
            prop_assert!((v_m[j] + pred.affine_velocity_mps[j] - v_s[j]).abs() <= 1e-9);
        }
    }
}

// ---------------------------------------------------------------- VO geometry

/// Angle between two non-zero vectors.
fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a.dot(b) / (a.norm() * b.norm())).clamp(-1.0, 1.0).acos()
}

/// Distance from `v` to the ray {t b, t ≥ 0}.
fn ray_distance(v: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let t = v.dot(b).max(0.0);
    (v - t * b).norm()
}

fn vec_strategy(planar: bool, lo: f64, hi: f64) -> impl Strategy<Value = Vector3<f64>> {
    (lo..hi, lo..hi, lo..hi)
        .prop_map(move |(x, y, z)| Vector3::new(x, y, if planar { 0.0 } else { z }))
}

fn cone_case() -> impl Strategy<Value = (bool, Vector3<f64>, f64, Vector3<f64>)> {
    any::<bool>().prop_flat_map(|planar| {
        (
            Just(planar),
            vec_strategy(planar, -3.0, 3.0).prop_filter("not tiny", |p| p.norm() > 0.3),
            0.05f64..0.95,
            vec_strategy(planar, -0.5, 0.5).prop_filter("not tiny", |v| v.norm() > 1e-3),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Inside/outside agrees with the half-angle; the nearest boundary is nearest among all
    /// generators; the normal is unit, ⊥ the generator, points away from the axis, lies in the
    /// plane of the axis and v_rel, and its half-plane excludes the cone.
    #[test]
    fn vo_cone_geometry((planar, rel, frac, v) in cone_case(), seed in any::<u64>()) {
        let r = frac * rel.norm();
        let VoGeometry::Cone(c) = vo::geometry(&rel, r) else {
            return Err(TestCaseError::fail("expected a cone for d > r"));
        };
        prop_assert!((c.half_angle_rad - (r / rel.norm()).asin()).abs() < 1e-12);
        let th = angle(&v, &rel);
        if (th - c.half_angle_rad).abs() > 1e-9 {
            prop_assert_eq!(c.contains(&v), th < c.half_angle_rad);
        }
        let b = c.nearest_boundary(&v);
        prop_assert!((b.direction.norm() - 1.0).abs() < 1e-12);
        prop_assert!((b.normal.norm() - 1.0).abs() < 1e-12);
        prop_assert!(b.normal.dot(&b.direction).abs() < 1e-12);
        prop_assert!((angle(&b.direction, &c.axis) - c.half_angle_rad).abs() < 1e-9);
        prop_assert!(b.normal.dot(&c.axis) < 0.0);
        if planar {
            prop_assert!(b.normal.z == 0.0 && b.direction.z == 0.0);
        }
        let plane_normal = c.axis.cross(&v);
        if plane_normal.norm() > 1e-6 {
            prop_assert!(b.normal.dot(&plane_normal).abs() < 1e-9 * (1.0 + plane_normal.norm()));
            // v_rel is on the normal's side of the axis.
            prop_assert!(b.normal.dot(&(v - v.dot(&c.axis) * c.axis)) > 0.0);
        }
        // Nearest among generators all around the cone (2-D: the two sides).
        let d_best = ray_distance(&v, &b.direction);
        let u1 = vo::starboard(&c.axis);
        let u2 = c.axis.cross(&u1);
        let (s, co) = c.half_angle_rad.sin_cos();
        let n_gen = if planar { 2 } else { 72 };
        for k in 0..n_gen {
            let phi = std::f64::consts::TAU * k as f64 / n_gen as f64;
            let side = if planar { u1 * phi.cos() } else { u1 * phi.cos() + u2 * phi.sin() };
            let g = co * c.axis + s * side;
            prop_assert!(d_best <= ray_distance(&v, &g) + 1e-9);
        }
        // The half-plane n·x ≥ 0 excludes the cone: random points inside have n·x ≤ 0.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..32 {
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let side = if planar { u1 * phi.cos().signum() } else { u1 * phi.cos() + u2 * phi.sin() };
            let t = rng.random_range(0.0..c.half_angle_rad);
            let x = rng.random_range(0.01..2.0) * (t.cos() * c.axis + t.sin() * side);
            prop_assert!(c.contains(&x) || t < 1e-9 || (c.half_angle_rad - t) < 1e-9);
            prop_assert!(b.normal.dot(&x) <= 1e-12);
        }
        if c.contains(&v) {
            // Escape: along +n, lands on the boundary, and is the shortest way out.
            prop_assert!(b.normal.dot(&v) < 0.0);
            let u = b.escape_increment;
            prop_assert!(u.norm() > 0.0);
            prop_assert!((u.normalize() - b.normal).norm() < 1e-6 || u.norm() < 1e-9);
            let out = v + u;
            prop_assert!((angle(&out, &c.axis) - c.half_angle_rad).abs() < 1e-6 || out.norm() < 1e-9);
            prop_assert!((u.norm() - d_best).abs() < 1e-9);
        } else {
            prop_assert!(b.normal.dot(&v) >= -1e-12);
            prop_assert_eq!(b.escape_increment, Vector3::zeros());
        }
    }

    /// Within the combined radius: Inside, pushing straight away.
    #[test]
    fn vo_inside_geometry(
        planar in any::<bool>(),
        rel in vec_strategy(false, -1.0, 1.0),
        extra in 0.0f64..1.0,
    ) {
        let rel = vo::flatten(rel, planar);
        prop_assume!(rel.norm() > 1e-6);
        let r = rel.norm() + extra;
        let g = vo::geometry(&rel, r);
        let VoGeometry::Inside { away, .. } = g else {
            return Err(TestCaseError::fail("expected inside for d <= r"));
        };
        prop_assert!((away + rel.normalize()).norm() < 1e-12);
        let hp = g.nearest_half_plane(&Vector3::zeros(), &Vector3::zeros(), 0.05);
        prop_assert!((hp.normal - away).norm() < 1e-15 && (hp.bound_mps - 0.05).abs() < 1e-15);
    }
}

// ---------------------------------------------------------------- QP bounds and VO rows

/// Δτ and τ of every solved QP within their bounds (raw solver output, before any clamping),
/// and every VO row satisfied whenever the slack is zero.
fn check_qp_step(ctl: &MpcController, cfg: &ControllerConfig, dims: usize) -> (bool, bool) {
    let dump = ctl.last_qp().expect("a QP ran");
    let solved = dump.status == "Solved" || dump.status == "AlmostSolved";
    if !solved {
        return (false, false);
    }
    let dtau = dump.dtau_n().expect("solution");
    for (a, seq) in dtau.iter().enumerate().take(dims) {
        let mut tau = dump.last_force_n[a];
        for d in seq {
            tau += d;
            assert!(
                *d >= cfg.dtau_min_n[a] - 1e-6 && *d <= cfg.dtau_max_n[a] + 1e-6,
                "Δτ {d}"
            );
            assert!(
                tau >= cfg.tau_min_n[a] - 1e-6 && tau <= cfg.tau_max_n[a] + 1e-6,
                "τ {tau}"
            );
        }
    }
    let info = ctl.last_step().expect("info");
    let slack = dump.slack_mps().expect("slack");
    let zero_slack = slack <= cfg.slack_tolerance_mps;
    if zero_slack {
        // "Zero" is below the slack tolerance: a row may miss its bound by that much.
        for row in &info.vo_rows {
            for (j, v) in info.predicted_velocity_mps.iter().enumerate() {
                // An incremental row j ≥ 2 bounds the change from the step before (eq 28).
                let prev = match (row.incremental, j) {
                    (true, 1..) => row.normal.dot(&info.predicted_velocity_mps[j - 1]),
                    _ => 0.0,
                };
                let nv = row.normal.dot(v) - prev;
                assert!(
                    nv >= row.bound_mps[j] - slack - 1e-6,
                    "VO row j={j}: {nv} < {} (slack {slack})",
                    row.bound_mps[j]
                );
            }
        }
    }
    (true, !info.vo_rows.is_empty() && zero_slack)
}

/// Run one robot from `start` along a line reference against constant-velocity obstacles;
/// returns the minimum centre distance to any obstacle and the final position error.
#[allow(clippy::too_many_arguments)]
fn run_avoidance(
    cfg: &ControllerConfig,
    seed: u64,
    start: Vector3<f64>,
    vel: Vector3<f64>,
    duration_s: f64,
    obstacles: &[(Vector3<f64>, Vector3<f64>, f64)],
    steps: usize,
    checks: &mut (usize, usize),
) -> (f64, f64) {
    let mut ctl = MpcController::new(cfg, variant_of(cfg.kind), seed);
    let mut robot = ToyRobot::new(start, 10.0);
    let dims = if cfg.planar { 2 } else { 3 };
    let mut min_d = f64::INFINITY;
    for k in 0..steps {
        let t = k as f64 * T_S;
        let nbs: Vec<BodyEstimate> = obstacles
            .iter()
            .map(|(p0, v, r)| BodyEstimate {
                position_m: p0 + v * t,
                velocity_mps: *v,
                avoidance_radius_m: *r,
                is_robot: false,
            })
            .collect();
        for nb in &nbs {
            min_d = min_d.min(vo::flatten(nb.position_m - robot.p, cfg.planar).norm());
        }
        let est = robot.estimate();
        let reference = line_reference(start, vel, t, duration_s, cfg.np);
        let out = ctl.step(&input(t, &est, &reference, &nbs, robot.tau));
        assert!(out.command.is_finite());
        assert_eq!(out.status, ControlStatus::Ok, "step {k}");
        let (solved, vo_checked) = check_qp_step(&ctl, cfg, dims);
        checks.0 += solved as usize;
        checks.1 += vo_checked as usize;
        robot.advance(out.command.force_n, 10);
    }
    let goal = start + vel * duration_s;
    (min_d, (robot.p - goal).norm())
}

#[test]
fn moac_avoids_a_crossing_obstacle_and_ampc_does_not() {
    // Fig 10: robot r 0.30 from (0, 1.2) to (0, −1.2) at −0.1 m/s; obstacle r 0.10 from
    // (0.2, −1.0) upwards at 0.1 m/s.
    let obstacles = [(
        Vector3::new(0.2, -1.0, 0.0),
        Vector3::new(0.0, 0.1, 0.0),
        0.1,
    )];
    let start = Vector3::new(0.0, 1.2, 0.0);
    let vel = Vector3::new(0.0, -0.1, 0.0);
    for form in [QpForm::Sparse, QpForm::Condensed] {
        let mut checks = (0, 0);
        let moac = ControllerConfig {
            qp_form: form,
            ..cfg(ControllerKind::MoacAmpc)
        };
        let (d_moac, err) = run_avoidance(&moac, 1, start, vel, 24.0, &obstacles, 300, &mut checks);
        assert!(d_moac >= 0.44, "{form:?}: MOAC min distance {d_moac}");
        assert!(err < 0.1, "{form:?}: MOAC final error {err}");
        assert!(checks.0 == 300 && checks.1 > 0, "{checks:?}");
    }
    let mut checks = (0, 0);
    let rs = cfg(ControllerKind::RsAmpc);
    let (d_rs, _) = run_avoidance(&rs, 7, start, vel, 24.0, &obstacles, 300, &mut checks);
    assert!(d_rs >= 0.40, "RS min distance {d_rs}");
    let ampc = cfg(ControllerKind::Ampc);
    let (d_ampc, _) = run_avoidance(&ampc, 1, start, vel, 24.0, &obstacles, 300, &mut checks);
    assert!(d_ampc < 0.35, "AMPC without VO should pass close: {d_ampc}");
}

#[test]
fn moac_3d_avoids_a_head_on_obstacle() {
    let obstacles = [(
        Vector3::new(2.0, 0.05, -0.5),
        Vector3::new(-0.1, 0.0, 0.0),
        0.3,
    )];
    let start = Vector3::new(0.0, 0.0, -0.5);
    let vel = Vector3::new(0.1, 0.0, 0.0);
    let moac = ControllerConfig {
        planar: false,
        ..cfg(ControllerKind::MoacAmpc)
    };
    let mut checks = (0, 0);
    let (d, _) = run_avoidance(&moac, 3, start, vel, 30.0, &obstacles, 250, &mut checks);
    assert!(d >= 0.64, "3-D MOAC min distance {d}");
    assert!(checks.1 > 0);
}

#[test]
fn rs_ampc_is_deterministic_per_seed() {
    let obstacle_p = Vector3::new(1.5, 0.02, 0.0);
    let rs = cfg(ControllerKind::RsAmpc);
    let run = |seed: u64| {
        let mut ctl = MpcController::new(&rs, MpcVariant::RsAmpc, seed);
        let mut robot = ToyRobot::new(Vector3::zeros(), 6.5);
        let mut forces = Vec::new();
        let mut escapes = 0;
        for k in 0..150 {
            let t = k as f64 * T_S;
            let nbs = [BodyEstimate {
                position_m: obstacle_p,
                velocity_mps: Vector3::zeros(),
                avoidance_radius_m: 0.1,
                is_robot: false,
            }];
            let est = robot.estimate();
            let reference = line_reference(
                Vector3::zeros(),
                Vector3::new(0.1, 0.0, 0.0),
                t,
                30.0,
                rs.np,
            );
            let out = ctl.step(&input(t, &est, &reference, &nbs, robot.tau));
            escapes += ctl
                .last_step()
                .and_then(|i| i.escape_velocity_mps)
                .is_some() as usize;
            forces.push(out.command.force_n);
            robot.advance(out.command.force_n, 5);
        }
        (forces, escapes)
    };
    let (a, ea) = run(11);
    let (b, _) = run(11);
    let (c, _) = run(12);
    assert_eq!(a, b);
    assert!(ea > 0, "RS never drew an escape");
    assert_ne!(a, c);
}

/// How far the QP of one MOAC step lets the obstacle's row give (the most any posed step falls
/// short of its bound on the planned velocities), and the slack ε, for a robot moving at
/// 0.05 m/s towards a ball coming at 0.04 m/s, 0.55 m ahead, and just inside two still robots'
/// radii, 0.6 m to each side (combined radius 0.65 m).
fn squeezed_robot_step(cfg: &ControllerConfig) -> (f64, f64) {
    let body = |x: f64, y: f64, vy: f64, r: f64, is_robot: bool| BodyEstimate {
        position_m: Vector3::new(x, y, 0.0),
        velocity_mps: Vector3::new(0.0, vy, 0.0),
        avoidance_radius_m: r,
        is_robot,
    };
    let neighbours = [
        body(-0.6, 0.0, 0.0, 0.3, true),
        body(0.6, 0.0, 0.0, 0.3, true),
        body(0.0, 0.55, -0.04, 0.15, false),
    ];
    let info = moac_step_at_origin(cfg, 0.05, 0.1, &neighbours);
    let ball = vo_row_of(&info, 2);
    (row_give(&info, ball), info.slack_mps)
}

/// One MOAC step of a robot at the origin moving along y at `vy_mps`, its reference moving at
/// `vy_ref_mps` from it, among `neighbours`: the step's info.
fn moac_step_at_origin(
    cfg: &ControllerConfig,
    vy_mps: f64,
    vy_ref_mps: f64,
    neighbours: &[BodyEstimate],
) -> MpcStepInfo {
    let robot = RobotEstimate {
        position_m: Vector3::zeros(),
        velocity_mps: Vector3::new(0.0, vy_mps, 0.0),
        yaw_rad: 0.0,
        yaw_rate_radps: 0.0,
    };
    let reference = line_reference(
        Vector3::zeros(),
        Vector3::new(0.0, vy_ref_mps, 0.0),
        0.0,
        100.0,
        cfg.np,
    );
    let mut ctl = MpcController::new(cfg, MpcVariant::MoacAmpc, 0);
    let out = ctl.step(&input(
        0.0,
        &robot,
        &reference,
        neighbours,
        Vector3::zeros(),
    ));
    assert_eq!(out.status, ControlStatus::Ok);
    ctl.last_step().expect("a step").clone()
}

/// The VO row of neighbour `n` in a step's info.
fn vo_row_of(info: &MpcStepInfo, n: usize) -> &VoRow {
    let k = info
        .active_neighbours
        .iter()
        .position(|&a| a == n)
        .expect("the neighbour's cone is active");
    &info.vo_rows[k]
}

/// How far `row` gives way in a step's plan: the most any posed step falls short of its bound
/// on the planned velocities.
fn row_give(info: &MpcStepInfo, row: &VoRow) -> f64 {
    row.steps
        .iter()
        .map(|&j| row.bound_mps[j] - row.normal.dot(&info.predicted_velocity_mps[j]))
        .fold(0.0, f64::max)
}

/// Regression, named after what broke: in the 100-robot formations and circle swap (12 of 20
/// seeds touching) a robot just inside two neighbours' radii on opposite sides was asked to leave
/// both at `vo_inside_escape_mps`, which no velocity does; the one shared slack ε paid for it, and
/// the obstacle's row gave way by as much: the robot drifted into the ball ahead. With the escape
/// ramped by depth and the obstacle's rows giving half the slack, the ball's row holds.
#[test]
fn a_robot_squeezed_between_two_neighbours_keeps_the_slack_off_the_obstacle_row() {
    let paper = cfg(ControllerKind::MoacAmpc);
    let (give_paper, slack_paper) = squeezed_robot_step(&paper);
    // The two inside rows conflict by 2 × 0.05 m/s: ε ≈ 0.05, and the ball's row gives it all.
    assert!(slack_paper > 0.04, "ε {slack_paper}");
    assert!(give_paper > 0.04, "the ball's row gave {give_paper}");
    let crowd = ControllerConfig {
        vo_inside_escape_ramp_s: 4.0,
        vo_obstacle_slack_weight: 0.5,
        ..paper
    };
    let (give, slack) = squeezed_robot_step(&crowd);
    // 0.05 m deep over 4 s: each inside row asks 0.0125 m/s; the ball's row gives half of ε.
    assert!(slack < 0.02, "ε {slack}");
    assert!(
        give <= 0.5 * slack + 1e-6,
        "the ball's row gave {give} of ε {slack}"
    );
    assert!(give < 0.25 * give_paper, "{give} vs {give_paper}");
}

/// One MOAC step of a robot at the origin pulled south at 0.1 m/s, with a robot neighbour deep
/// inside its radius to the south (0.36 m, combined radius 0.65 m) and one just inside it to the
/// north (0.6 m): (how far the deep row gives way at most, ε, the two rows' slack weights).
fn jammed_robot_step(cfg: &ControllerConfig) -> (f64, f64, f64, f64) {
    let body = |y: f64| BodyEstimate {
        position_m: Vector3::new(0.0, y, 0.0),
        velocity_mps: Vector3::zeros(),
        avoidance_radius_m: 0.3,
        is_robot: true,
    };
    let info = moac_step_at_origin(cfg, -0.03, -0.1, &[body(-0.36), body(0.6)]);
    let (deep, shallow) = (vo_row_of(&info, 0), vo_row_of(&info, 1));
    (
        row_give(&info, deep),
        info.slack_mps,
        deep.slack_weight,
        shallow.slack_weight,
    )
}

/// Regression, named after what broke: `circle_100` seed 1 touched (robot-17~robot-78 at 211 s)
/// in the centre's jam, every neighbour within 0.45–0.55 m: the one shared slack loosened every
/// row alike, so the row of the neighbour 0.31 m away (shells 1 cm apart) gave way as much as
/// those with room to spare. With `vo_slack_depth_m` the deep row keeps to 5 % of ε.
#[test]
fn in_a_jam_the_deepest_neighbours_row_gives_the_least_slack() {
    let crowd = ControllerConfig {
        vo_inside_escape_ramp_s: 4.0,
        ..cfg(ControllerKind::MoacAmpc)
    };
    let (give_before, slack_before, w_deep, w_shallow) = jammed_robot_step(&crowd);
    assert_eq!((w_deep, w_shallow), (1.0, 1.0));
    assert!(slack_before > 0.0, "ε {slack_before}");
    let depth = ControllerConfig {
        vo_slack_depth_m: 0.2,
        ..crowd
    };
    let (give, slack, w_deep, w_shallow) = jammed_robot_step(&depth);
    // 0.29 m deep: the floor; ~0.05 m deep: ~1 − 0.05/0.2 (the observer predicts the robot
    // over its latency, 1.5 mm further south at −0.03 m/s).
    assert_eq!(w_deep, 0.05);
    assert!((w_shallow - 0.75).abs() < 0.02, "{w_shallow}");
    assert!(
        give <= 0.05 * slack + 1e-6,
        "the deep row gave {give} of ε {slack}"
    );
    assert!(give < 0.5 * give_before, "{give} vs {give_before}");
}

// ---------------------------------------------------------------- fallbacks

fn one_step(
    cfg: &ControllerConfig,
    robot: &RobotEstimate,
) -> (
    shoal::control::ControlOutput,
    Option<shoal::control::QpDump>,
) {
    let mut ctl = build_controller(cfg, &PlantConfig::default(), 0);
    let reference = line_reference(
        Vector3::new(1.0, 1.0, 0.0),
        Vector3::zeros(),
        0.0,
        0.0,
        cfg.np,
    );
    let out = ctl.step(&input(
        0.0,
        robot,
        &reference,
        &[],
        Vector3::new(0.2, 0.0, 0.0),
    ));
    (out, ctl.last_qp())
}

fn still_robot() -> RobotEstimate {
    RobotEstimate {
        position_m: Vector3::zeros(),
        velocity_mps: Vector3::new(0.1, -0.05, 0.0),
        yaw_rad: 0.0,
        yaw_rate_radps: 0.0,
    }
}

#[test]
fn forced_failures_fall_back_with_finite_commands() {
    for form in [QpForm::Sparse, QpForm::Condensed] {
        // max_iter = 1: MaxIterations.
        let c = ControllerConfig {
            solver_max_iter: 1,
            qp_form: form,
            ..cfg(ControllerKind::Mpc)
        };
        let (out, dump) = one_step(&c, &still_robot());
        assert!(out.command.is_finite());
        assert!(
            matches!(out.status, ControlStatus::Fallback(ref r) if r.contains("MaxIterations")),
            "{:?}",
            out.status
        );
        assert_eq!(dump.unwrap().status, "MaxIterations");
        // Contradictory bounds (τ_min > τ_max; validation would refuse them): infeasible.
        let c = ControllerConfig {
            tau_min_n: [1.0; 3],
            tau_max_n: [-1.0; 3],
            qp_form: form,
            ..cfg(ControllerKind::MoacAmpc)
        };
        let (out, _) = one_step(&c, &still_robot());
        assert!(out.command.is_finite());
        assert!(
            matches!(out.status, ControlStatus::Fallback(_)),
            "{:?}",
            out.status
        );
    }
    // Non-finite estimate: no QP, a finite command.
    let mut bad = still_robot();
    bad.velocity_mps.x = f64::NAN;
    let (out, dump) = one_step(&cfg(ControllerKind::Ampc), &bad);
    assert!(out.command.is_finite());
    assert!(matches!(out.status, ControlStatus::Fallback(_)));
    assert!(dump.is_none());
}

#[test]
fn fallback_follows_the_shifted_plan_then_brakes() {
    let c = cfg(ControllerKind::Mpc);
    let mut ctl = MpcController::new(&c, MpcVariant::Mpc, 0);
    let robot = still_robot();
    let reference = line_reference(
        Vector3::new(1.0, 1.0, 0.0),
        Vector3::zeros(),
        0.0,
        0.0,
        c.np,
    );
    let out = ctl.step(&input(0.0, &robot, &reference, &[], Vector3::zeros()));
    assert_eq!(out.status, ControlStatus::Ok);
    let plan = ctl.last_step().unwrap().tau_n.clone();
    assert!((out.command.force_n.xy() - plan[0].xy()).norm() < 1e-12);
    let mut bad = robot;
    bad.position_m.y = f64::INFINITY;
    let mut last = out.command.force_n;
    for (i, planned) in plan.iter().enumerate().skip(1) {
        let o = ctl.step(&input(0.1 * i as f64, &bad, &reference, &[], last));
        assert!(matches!(o.status, ControlStatus::Fallback(_)));
        assert!(
            (o.command.force_n.xy() - planned.xy()).norm() < 1e-9,
            "step {i}"
        );
        last = o.command.force_n;
    }
    // Plan spent: brake towards −m v, within the Δτ bounds.
    let o = ctl.step(&input(2.0, &bad, &reference, &[], last));
    assert!(o.command.is_finite());
    let d = o.command.force_n.xy() - last.xy();
    assert!(d.x.abs() <= 0.3 + 1e-12 && d.y.abs() <= 0.3 + 1e-12);
    assert!(d.x < 0.0, "brake opposes +x velocity: {d:?}");
    assert_eq!(ctl.stats().fallbacks, plan.len() as u64);
}

// ---------------------------------------------------------------- closed-loop sanity

#[test]
fn mpc_and_ampc_converge_to_a_step_on_their_own_model() {
    for kind in [ControllerKind::Mpc, ControllerKind::Ampc] {
        for form in [QpForm::Sparse, QpForm::Condensed] {
            let c = ControllerConfig {
                qp_form: form,
                ..cfg(kind)
            };
            let mut ctl = build_controller(&c, &PlantConfig::default(), 0);
            // The controller's own model: nonlinear eq 9 with its mass, one Euler step per T.
            let mut robot = ToyRobot::new(Vector3::new(0.0, 0.0, -0.5), 6.5);
            let goal = Vector3::new(1.0, -0.5, -0.5);
            let reference = line_reference(goal, Vector3::zeros(), 0.0, 0.0, c.np);
            for k in 0..400 {
                let est = robot.estimate();
                let out = ctl.step(&input(k as f64 * T_S, &est, &reference, &[], robot.tau));
                assert_eq!(out.status, ControlStatus::Ok);
                assert!(out.command.force_n.x.abs() <= 1.5 + 1e-9);
                robot.advance(out.command.force_n, 1);
            }
            let err = (robot.p - goal).norm();
            assert!(err < 0.02, "{kind:?} {form:?}: final error {err}");
            assert!(
                robot.v.norm() < 0.01,
                "{kind:?} {form:?}: still moving {:?}",
                robot.v
            );
        }
    }
}

#[test]
fn ampc_weight_rises_with_error() {
    let c = cfg(ControllerKind::Ampc);
    let ctl = MpcController::new(&c, MpcVariant::Ampc, 0);
    let mut prev = 0.0;
    // K_ada is per centimetre (1000 /m): the weight saturates at Q_base within a few mm.
    for e in [0.0, 0.0005, 0.001, 0.002, 0.003, 0.005, 0.03] {
        let w = ctl.adaptive_weight(10.0, e);
        assert!(w > prev, "weight at {e}: {w} ≤ {prev}");
        assert!((ctl.adaptive_weight(10.0, -e) - w).abs() < 1e-15);
        prev = w;
    }
    assert!((ctl.adaptive_weight(10.0, 0.0) - 10.0 / (1.0 + 2.5f64.exp())).abs() < 1e-12);
    assert!(prev > 9.99);
    // And through a step: a bigger offset from the reference gives a bigger weight on that axis.
    let mut weights = Vec::new();
    for dy in [0.001, 0.004] {
        let mut ctl = MpcController::new(&c, MpcVariant::Ampc, 0);
        let reference =
            line_reference(Vector3::new(0.0, dy, 0.0), Vector3::zeros(), 0.0, 0.0, c.np);
        let robot = RobotEstimate {
            velocity_mps: Vector3::zeros(),
            ..still_robot()
        };
        ctl.step(&input(0.0, &robot, &reference, &[], Vector3::zeros()));
        let info = ctl.last_step().unwrap();
        assert!((info.mean_error_m.y + dy).abs() < 1e-12);
        weights.push(info.weights_pm2.y);
    }
    assert!(weights[1] > weights[0], "{weights:?}");
    // Plain MPC keeps Q_base.
    let mut mpc = MpcController::new(&cfg(ControllerKind::Mpc), MpcVariant::Mpc, 0);
    let reference = line_reference(
        Vector3::new(0.0, 0.5, 0.0),
        Vector3::zeros(),
        0.0,
        0.0,
        c.np,
    );
    mpc.step(&input(
        0.0,
        &still_robot(),
        &reference,
        &[],
        Vector3::zeros(),
    ));
    assert_eq!(mpc.last_step().unwrap().weights_pm2.y, c.q_base_pm2[1]);
}

#[test]
fn qp_dump_roundtrips_through_json() {
    let c = cfg(ControllerKind::MoacAmpc);
    let mut ctl = build_controller(&c, &PlantConfig::default(), 5);
    let nbs = [BodyEstimate {
        position_m: Vector3::new(0.8, 0.1, 0.0),
        velocity_mps: Vector3::new(-0.05, 0.0, 0.0),
        avoidance_radius_m: 0.1,
        is_robot: true,
    }];
    let robot = RobotEstimate {
        velocity_mps: Vector3::new(0.1, 0.0, 0.0),
        ..still_robot()
    };
    let reference = line_reference(
        Vector3::zeros(),
        Vector3::new(0.1, 0.0, 0.0),
        0.0,
        30.0,
        c.np,
    );
    let out = ctl.step(&input(0.0, &robot, &reference, &nbs, Vector3::zeros()));
    assert_eq!(out.status, ControlStatus::Ok);
    assert!(out.solve_us.is_some());
    let dump = ctl.last_qp().unwrap();
    assert_eq!(dump.n_vo, 1);
    let text = serde_json::to_string(&dump).unwrap();
    let back: shoal::control::QpDump = serde_json::from_str(&text).unwrap();
    assert_eq!(back, dump);
    // The stored P is the upper triangle.
    for col in 0..back.p.ncols {
        for k in back.p.colptr[col]..back.p.colptr[col + 1] {
            assert!(back.p.rowval[k] <= col);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random states, references, last forces and neighbours: every solved QP keeps Δτ and τ
    /// within bounds, every VO row holds when the slack is zero, every command is finite.
    #[test]
    fn random_steps_respect_bounds_and_vo_rows(
        planar in any::<bool>(),
        sparse in any::<bool>(),
        v in vec_strategy(false, -0.3, 0.3),
        goal in vec_strategy(false, -2.0, 2.0),
        last in vec_strategy(false, -1.6, 1.6),
        nbs in proptest::collection::vec(
            (vec_strategy(false, -1.1, 1.1), vec_strategy(false, -0.15, 0.15), 0.05f64..0.4),
            0..4,
        ),
        rs in any::<bool>(),
        incremental in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let kind = if rs { ControllerKind::RsAmpc } else { ControllerKind::MoacAmpc };
        let c = ControllerConfig {
            planar,
            qp_form: if sparse { QpForm::Sparse } else { QpForm::Condensed },
            vo_form: if incremental { VoForm::Incremental } else { VoForm::Absolute },
            ..cfg(kind)
        };
        let mut ctl = MpcController::new(&c, variant_of(kind), seed);
        let robot = RobotEstimate { velocity_mps: v, ..still_robot() };
        let neighbours: Vec<BodyEstimate> = nbs
            .iter()
            .map(|(p, nv, r)| BodyEstimate {
                position_m: *p,
                velocity_mps: *nv,
                avoidance_radius_m: *r,
                is_robot: false,
            })
            .collect();
        let reference = line_reference(goal, Vector3::new(0.05, 0.0, 0.0), 0.0, 10.0, c.np);
        let out = ctl.step(&input(0.0, &robot, &reference, &neighbours, last));
        prop_assert!(out.command.is_finite());
        let (solved, _) = check_qp_step(&ctl, &c, if planar { 2 } else { 3 });
        prop_assert!(solved, "status {:?}", out.status);
        prop_assert_eq!(out.status, ControlStatus::Ok);
        for a in 0..3 {
            prop_assert!(out.command.force_n[a].abs() <= 1.5 + 1e-9);
        }
    }
}

// ---------------------------------------------------------------- offset-free tracking

/// A line reference at 0.1 m/s along x with a steady 0.1 m/s current across it (open water,
/// direct actuation): the largest tracking error while the reference moves, after 15 s.
fn cross_current_error_m(kind: &str, offset_free: &str) -> f64 {
    let text = format!(
        r#"
        name = "cross_current"
        duration_s = 30.0
        [pool]
        kind = "open"
        [[robots]]
        start_m = [0.0, 0.0, -0.5]
        reference = {{ kind = "line", end_m = [3.0, 0.0, -0.5], speed_mps = 0.1 }}
        [currents.steady]
        velocity_mps = [0.0, 0.1, 0.0]
        [controller]
        kind = "{kind}"
        offset_free = "{offset_free}"
        "#
    );
    let model = shoal::Model::from_toml(&text, "cross_current.toml", &[]).unwrap();
    let mut sim = shoal::Simulation::new(&model).unwrap();
    let mut worst: f64 = 0.0;
    while !sim.finished() {
        sim.step().unwrap();
        let r = sim.last_step().unwrap();
        if r.t_s >= 15.0 {
            worst = worst.max((r.robots[0].position_m - r.references_m[0]).norm());
        }
    }
    worst
}

#[test]
fn a_steady_cross_current_leaves_at_most_2_cm_of_tracking_error() {
    for kind in ["mpc", "ampc", "moac-ampc"] {
        let e = cross_current_error_m(kind, "observer");
        assert!(e <= 0.02, "{kind}: steady-state error {e} m");
    }
    // Without offset-free tracking the current's drag pushes the robot well off the line.
    let off = cross_current_error_m("ampc", "off");
    assert!(off > 0.05, "no offset-free tracking: {off} m");
}

#[test]
fn the_observer_filters_noise_and_the_integral_winds_within_its_limit() {
    // A robot at rest, measured with 1 cm / 1 cm/s white noise: the observer's estimate the
    // QP starts from moves far less than the readings.
    let c = ControllerConfig {
        observer_position_sigma_m: Some(0.01),
        observer_velocity_sigma_mps: Some(0.01),
        ..cfg(ControllerKind::Ampc)
    };
    let mut ctl = MpcController::new(&c, MpcVariant::Ampc, 0);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let reference = line_reference(Vector3::zeros(), Vector3::zeros(), 0.0, 0.0, c.np);
    let (mut raw, mut filtered) = (0.0, 0.0);
    let mut last = Vector3::zeros();
    for k in 0..200 {
        let noise = Vector3::new(
            rng.random_range(-0.017..0.017),
            rng.random_range(-0.017..0.017),
            0.0,
        );
        let robot = RobotEstimate {
            position_m: noise,
            velocity_mps: noise,
            ..still_robot()
        };
        let out = ctl.step(&input(k as f64 * T_S, &robot, &reference, &[], last));
        last = out.command.force_n;
        if k >= 50 {
            let info = ctl.last_step().unwrap();
            raw += noise.x.powi(2);
            filtered += info.estimated_velocity_mps.x.powi(2);
        }
    }
    assert!(filtered < 0.2 * raw, "filtered {filtered} vs raw {raw}");
    let integral = ControllerConfig {
        offset_free: OffsetFree::Integral,
        ..cfg(ControllerKind::Mpc)
    };
    let mut ctl = MpcController::new(&integral, MpcVariant::Mpc, 0);
    let off = RobotEstimate {
        position_m: Vector3::new(0.5, 0.0, 0.0),
        ..still_robot()
    };
    for k in 0..500 {
        ctl.step(&input(
            k as f64 * T_S,
            &off,
            &reference,
            &[],
            Vector3::zeros(),
        ));
    }
    let d = ctl.last_step().unwrap().disturbance_n;
    assert!((d.x - integral.tau_max_n[0]).abs() < 1e-12, "{d:?}");
}

#[test]
fn ampc_reads_k_ada_per_centimetre_and_keeps_its_floor() {
    let c = cfg(ControllerKind::Ampc);
    let ctl = MpcController::new(&c, MpcVariant::Ampc, 0);
    // The paper's K_ada = 10 per cm: a 1 cm mean error already gives ~Q_base.
    assert!(ctl.adaptive_weight(10.0, 0.01) > 9.99);
    assert!((ctl.adaptive_weight(10.0, 0.0) - 10.0 / (1.0 + 2.5f64.exp())).abs() < 1e-12);
    // A floor holds the weight up where eq 22 would let it fall.
    let floored = ControllerConfig {
        ampc_weight_floor_pm2: [5.0; 3],
        ..c.clone()
    };
    let mut ctl = MpcController::new(&floored, MpcVariant::Ampc, 0);
    let at_rest = RobotEstimate {
        velocity_mps: Vector3::zeros(),
        ..still_robot()
    };
    let reference = line_reference(Vector3::zeros(), Vector3::zeros(), 0.0, 0.0, c.np);
    ctl.step(&input(0.0, &at_rest, &reference, &[], Vector3::zeros()));
    assert_eq!(ctl.last_step().unwrap().weights_pm2.x, 5.0);
    // Shared X/Y weight (§3.1): x follows the y error.
    let shared = ControllerConfig {
        ampc_weight_axes: shoal::scenario::AmpcWeightAxes::SharedY,
        ..c.clone()
    };
    let mut ctl = MpcController::new(&shared, MpcVariant::Ampc, 0);
    let reference = line_reference(
        Vector3::new(0.0, 0.002, 0.0),
        Vector3::zeros(),
        0.0,
        0.0,
        c.np,
    );
    ctl.step(&input(0.0, &at_rest, &reference, &[], Vector3::zeros()));
    let w = ctl.last_step().unwrap().weights_pm2;
    assert_eq!(w.x, w.y);
    assert!(w.y < 10.0 && w.y > 1.0, "{w:?}");
}
