//! Physics of the world: closed forms of the hydrodynamics, buoyancy, obstacle kinematics,
//! actuation and contacts.

use nalgebra::Vector3;
use shoal::actuation::Actuator;
use shoal::control::Command;
use shoal::hydro::{stopping_distance_m, terminal_speed_mps};
use shoal::scenario::{ActuationConfig, ActuationKind};
use shoal::world::{PairKind, World};
use shoal::Model;

/// Default plant: m + m_a = 10 kg, D_l = 2 / 2 / 3, D_nl = 18 / 18 / 30.
const M: f64 = 10.0;
const B_XY: f64 = 2.0;
const C_XY: f64 = 18.0;

fn scenario(text: &str) -> Model {
    Model::from_toml(text, "physics.toml", &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// One robot in open water at `start`, yaw `yaw`, physics step `dt`.
fn open_robot(dt: f64, yaw: f64) -> Model {
    scenario(&format!(
        r#"
        name = "physics"
        duration_s = 100.0
        physics_dt_s = {dt}
        pool = {{ kind = "open" }}
        [[robots]]
        start_m = [0.0, 0.0, -0.5]
        yaw_rad = {yaw}
        "#
    ))
}

/// Coast from `v0` along world `dir` until v < 1e-4 m/s; total distance including the linear tail.
fn coast_distance(dt: f64, v0: f64, yaw: f64, dir: Vector3<f64>) -> f64 {
    let mut w = World::new(&open_robot(dt, yaw));
    let mut n = 0;
    let start = w.robot_state(0).position_m;
    w.set_robot_velocity(0, &(dir * v0), 0.0);
    let mut steps = 0;
    loop {
        tick(&mut w, &mut n, &[], &[]);
        steps += 1;
        let v = w.robot_state(0).velocity_mps.norm();
        if v < 1e-4 {
            let travelled = (w.robot_state(0).position_m - start).dot(&dir);
            // Below 1e-4 m/s the quadratic term is negligible: the rest is m v / b.
            return travelled + M * v / B_XY;
        }
        assert!(steps < 10_000_000, "never stopped");
    }
}

#[test]
fn coasting_stops_at_the_closed_form_distance() {
    for (v0, yaw, dir) in [
        (0.5, 0.0, Vector3::x()),
        (1.0, 0.0, Vector3::x()),
        // Body x along world y: checks the body-frame rotation.
        (1.0, std::f64::consts::FRAC_PI_2, Vector3::y()),
    ] {
        let exact = stopping_distance_m(M, B_XY, C_XY, v0);
        let got = coast_distance(0.005, v0, yaw, dir);
        let rel = (got - exact).abs() / exact;
        assert!(rel < 0.005, "v0 {v0}: {got} m vs {exact} m ({rel:.2e})");
    }
}

#[test]
fn terminal_velocity_under_constant_thrust() {
    for f in [0.5, 1.5] {
        let mut w = World::new(&open_robot(0.005, 0.3));
        let mut n = 0;
        let force = Vector3::new(f * 0.3f64.cos(), f * 0.3f64.sin(), 0.0);
        for _ in 0..(40.0 / 0.005) as usize {
            tick(&mut w, &mut n, &[(force, 0.0)], &[]);
        }
        let v = w.robot_state(0).velocity_mps.norm();
        let exact = terminal_speed_mps(B_XY, C_XY, f);
        let rel = (v - exact).abs() / exact;
        assert!(rel < 0.005, "F {f}: {v} vs {exact} ({rel:.2e})");
    }
    // Vertical: D_l,z = 3, D_nl,z = 30 through the z effective-mass scaling.
    let mut w = World::new(&open_robot(0.005, 0.0));
    let mut n = 0;
    for _ in 0..(40.0 / 0.005) as usize {
        tick(&mut w, &mut n, &[(Vector3::new(0.0, 0.0, -1.0), 0.0)], &[]);
    }
    let vz = w.robot_state(0).velocity_mps.z;
    let exact = -terminal_speed_mps(3.0, 30.0, 1.0);
    assert!((vz - exact).abs() / exact.abs() < 0.005, "{vz} vs {exact}");
}

#[test]
fn terminal_velocity_follows_the_water() {
    // At rest in a steady current and without thrust the robot drifts with the water.
    let mut w = World::new(&open_robot(0.005, 0.0));
    let mut n = 0;
    let current = Vector3::new(0.1, -0.05, 0.0);
    for _ in 0..(40.0 / 0.005) as usize {
        tick(&mut w, &mut n, &[], &[current]);
    }
    let v = w.robot_state(0).velocity_mps;
    assert!((v - current).norm() < 1e-4, "{v:?}");
}

#[test]
fn neutral_buoyancy_holds_depth_for_a_minute() {
    for pool in ["{ kind = \"open\" }", "{ kind = \"pool\" }"] {
        let s = scenario(&format!(
            r#"
            name = "buoyancy"
            duration_s = 60.0
            pool = {pool}
            [[robots]]
            start_m = [1.6, 1.1, -0.5]
            [[robots]]
            start_m = [1.0, 0.5, -0.2]
            "#
        ));
        let mut w = World::new(&s);
        let mut n = 0;
        let z0: Vec<f64> = (0..2).map(|i| w.robot_state(i).position_m.z).collect();
        for _ in 0..(60.0f64 / w.dt_s()).round() as usize {
            tick(&mut w, &mut n, &[], &[]);
        }
        for (i, z) in z0.iter().enumerate() {
            let dz = (w.robot_state(i).position_m.z - z).abs();
            assert!(dz < 1e-3, "{pool}: robot {i} drifted {dz} m");
        }
    }
    // A buoyant robot does rise, at the vertical terminal speed of its offset.
    let s = scenario(
        r#"
        name = "buoyant"
        duration_s = 20.0
        pool = { kind = "open" }
        [[robots]]
        start_m = [0.0, 0.0, -5.0]
        plant = { buoyancy_offset_n = 0.5 }
        "#,
    );
    let mut w = World::new(&s);
    let mut n = 0;
    for _ in 0..4000 {
        tick(&mut w, &mut n, &[], &[]);
    }
    let vz = w.robot_state(0).velocity_mps.z;
    let exact = terminal_speed_mps(3.0, 30.0, 0.5);
    assert!((vz - exact).abs() / exact < 0.005, "{vz} vs {exact}");
}

fn obstacle_world(path: &str, seed: u64) -> World {
    let s = scenario(&format!(
        r#"
        name = "obstacle"
        duration_s = 100.0
        seed = {seed}
        pool = {{ kind = "open" }}
        [[robots]]
        start_m = [0.0, 5.0, -0.5]
        [[obstacles]]
        radius_m = 0.1
        path = {path}
        "#
    ));
    World::new(&s)
}

/// One physics step of `w`, which has taken `n` steps so far (the simulation's clock does this
/// in a run).
fn tick(
    w: &mut World,
    n: &mut u64,
    wrenches: &[(Vector3<f64>, f64)],
    currents: &[Vector3<f64>],
) -> Vec<shoal::world::PairSample> {
    let dt = w.dt_s();
    let (t0, t1) = (*n as f64 * dt, (*n + 1) as f64 * dt);
    *n += 1;
    w.step(t0, t1, wrenches, currents).to_vec()
}

/// Step `w` (which has taken `n` steps so far) until `t` s.
fn run_to(w: &mut World, n: &mut u64, t: f64) {
    while (*n as f64) * w.dt_s() < t - 1e-9 {
        tick(w, n, &[], &[]);
    }
}

#[test]
fn obstacle_follows_its_line_then_stops() {
    let mut w = obstacle_world(
        "{ start_m = [0.0, 0.0, -0.5], end_m = [1.0, 0.0, -0.5], speed_mps = 0.1, start_delay_s = 2.0 }",
        1,
    );
    let mut n = 0;
    run_to(&mut w, &mut n, 1.0);
    assert_eq!(w.obstacle_state(0).position_m, Vector3::new(0.0, 0.0, -0.5));
    assert_eq!(w.obstacle_state(0).velocity_mps, Vector3::zeros());
    run_to(&mut w, &mut n, 7.0);
    let st = w.obstacle_state(0);
    assert!(
        (st.position_m - Vector3::new(0.5, 0.0, -0.5)).norm() < 1e-9,
        "{st:?}"
    );
    assert!((st.velocity_mps - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
    // The rapier collider is where the path says (seen through the parry sample).
    let robot = w.robot_state(0).position_m;
    let sample = w.pair_samples()[w.robot_obstacle_index(0, 0).unwrap()];
    assert_eq!(sample.kind, PairKind::RobotObstacle);
    assert!((sample.centre_distance_m - (robot - st.position_m).norm()).abs() < 1e-5);
    run_to(&mut w, &mut n, 15.0);
    let st = w.obstacle_state(0);
    assert!((st.position_m - Vector3::new(1.0, 0.0, -0.5)).norm() < 1e-12);
    assert_eq!(st.velocity_mps, Vector3::zeros());
}

#[test]
fn obstacle_bounces_back_along_its_line() {
    let mut w = obstacle_world(
        "{ start_m = [0.0, 0.0, -0.5], end_m = [0.0, 2.0, -0.5], speed_mps = 0.2, at_end = \"bounce\" }",
        1,
    );
    let mut n = 0;
    run_to(&mut w, &mut n, 13.0);
    let st = w.obstacle_state(0);
    // 2.6 m travelled: 2 m out, 0.6 m back.
    assert!(
        (st.position_m - Vector3::new(0.0, 1.4, -0.5)).norm() < 1e-9,
        "{st:?}"
    );
    assert!((st.velocity_mps - Vector3::new(0.0, -0.2, 0.0)).norm() < 1e-12);
    run_to(&mut w, &mut n, 21.0);
    let st = w.obstacle_state(0);
    assert!(
        (st.position_m - Vector3::new(0.0, 0.2, -0.5)).norm() < 1e-9,
        "{st:?}"
    );
    assert!((st.velocity_mps - Vector3::new(0.0, 0.2, 0.0)).norm() < 1e-12);
}

#[test]
fn speed_wander_is_reproducible_and_in_range() {
    let path = "{ kind = \"waypoints\", start_m = [0.0, 0.0, -0.5], points_m = [[3.0, 0.0, -0.5], [3.0, 2.0, -0.5]], speed_mps = 0.1, speed_range_mps = [0.06, 0.16], speed_change_period_s = 1.5, at_end = \"loop\" }";
    let trace = |seed: u64| {
        let mut w = obstacle_world(path, seed);
        let mut n = 0;
        let mut out = Vec::new();
        for _ in 0..12_000 {
            tick(&mut w, &mut n, &[], &[]);
            out.push(w.obstacle_state(0));
        }
        out
    };
    let a = trace(7);
    let b = trace(7);
    let c = trace(8);
    assert_eq!(a, b, "same seed, same motion");
    assert_ne!(a, c, "another seed, another motion");
    let speeds: Vec<f64> = a.iter().map(|s| s.velocity_mps.norm()).collect();
    let (lo, hi) = speeds
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(lo >= 0.06 - 1e-12 && hi <= 0.16 + 1e-12, "{lo}..{hi}");
    assert!(hi - lo > 0.03, "the speed does vary: {lo}..{hi}");
    // Consecutive positions are consistent with the reported speed (no jumps on the closed loop).
    for (p, q) in a.iter().zip(a.iter().skip(1)) {
        assert!((q.position_m - p.position_m).norm() <= 0.16 * 0.005 + 1e-9);
    }
}

fn jets(lag_s: f64) -> ActuationConfig {
    ActuationConfig {
        kind: ActuationKind::XJets,
        lag_s,
        ..ActuationConfig::default()
    }
}

#[test]
fn x_jets_base_thrusts_cancel() {
    let cfg = jets(0.1);
    let mut a = Actuator::new(&cfg);
    let out = a.actuate(&Command::default(), 0.7, 0.005);
    let thrusts = out.jet_thrusts_n.unwrap();
    for t in thrusts {
        assert!((t - cfg.base_thrust_n).abs() < 1e-12);
    }
    assert!(out.force_world_n.norm() < 1e-12, "{:?}", out.force_world_n);
    assert!(out.torque_z_nm.abs() < 1e-12);
    assert!(!out.saturated);
    // And the matrix itself: equal thrusts are in its null space.
    let w = a.allocation() * nalgebra::Vector4::repeat(1.0);
    assert!(w.norm() < 1e-12);
}

#[test]
fn x_jets_reproduce_an_achievable_command() {
    let cfg = jets(0.0);
    let mut a = Actuator::new(&cfg);
    let cmd = Command {
        force_n: Vector3::new(0.35, -0.2, 0.4),
        torque_z_nm: 0.015,
    };
    let out = a.actuate(&cmd, 0.4, 0.005);
    assert!(!out.saturated);
    // The vertical force too: the four jets tilt together (the fixed point converges to 1e-12).
    assert!((out.force_world_n - cmd.force_n).norm() < 1e-9, "{out:?}");
    assert!((out.torque_z_nm - cmd.torque_z_nm).abs() < 1e-9);
    for t in out.jet_thrusts_n.unwrap() {
        assert!(t >= cfg.base_thrust_n - cfg.jet_bound_n - 1e-12);
        assert!(t <= cfg.base_thrust_n + cfg.jet_bound_n + 1e-12);
    }
}

#[test]
fn x_jets_saturate_an_unachievable_command() {
    let cfg = jets(0.0);
    let mut a = Actuator::new(&cfg);
    let cmd = Command {
        force_n: Vector3::new(3.0, 1.0, 0.0),
        torque_z_nm: 0.0,
    };
    let out = a.actuate(&cmd, -0.3, 0.005);
    assert!(out.saturated);
    let thrusts = out.jet_thrusts_n.unwrap();
    for t in thrusts {
        assert!(t >= cfg.base_thrust_n - cfg.jet_bound_n - 1e-12);
        assert!(t <= cfg.base_thrust_n + cfg.jet_bound_n + 1e-12);
    }
    // Some jet sits on its bound, and the wrench keeps the command's direction.
    assert!(thrusts
        .iter()
        .any(|t| (t - cfg.base_thrust_n).abs() > cfg.jet_bound_n - 1e-9));
    let f = out.force_world_n.xy();
    assert!(f.norm() < cmd.force_n.xy().norm());
    assert!(f.normalize().dot(&cmd.force_n.xy().normalize()) > 1.0 - 1e-12);
    assert!(out.torque_z_nm.abs() < 1e-12);
}

#[test]
fn direct_lag_reaches_63_percent_at_one_time_constant() {
    let cfg = ActuationConfig {
        lag_s: 0.1,
        ..ActuationConfig::default()
    };
    let mut a = Actuator::new(&cfg);
    let cmd = Command {
        force_n: Vector3::new(1.0, -1.0, 0.5),
        torque_z_nm: 0.1,
    };
    let mut out = a.actuate(&cmd, 0.0, 0.005);
    for _ in 1..20 {
        out = a.actuate(&cmd, 0.0, 0.005);
    }
    let frac = 1.0 - (-1.0f64).exp();
    assert!(
        (out.force_world_n - cmd.force_n * frac).norm() < 1e-12,
        "{out:?}"
    );
    assert!((out.torque_z_nm - 0.1 * frac).abs() < 1e-12);
    assert!(!out.saturated);
    // No lag: immediate.
    let mut a = Actuator::new(&ActuationConfig {
        lag_s: 0.0,
        ..ActuationConfig::default()
    });
    assert_eq!(a.actuate(&cmd, 0.0, 0.005).force_world_n, cmd.force_n);
}

#[test]
fn robot_pushed_into_a_wall_touches_it_and_stays_in() {
    let s = scenario(
        r#"
        name = "wall"
        duration_s = 10.0
        [[robots]]
        start_m = [0.4, 1.1, -0.5]
        "#,
    );
    let mut w = World::new(&s);
    let mut n = 0;
    let west = w.robot_wall_index(0, 1).unwrap();
    assert!(!w.pair_samples()[west].touching);
    let mut touching_steps = 0;
    for _ in 0..2000 {
        let samples = tick(&mut w, &mut n, &[(Vector3::new(-1.0, 0.0, 0.0), 0.0)], &[]);
        if samples[west].touching {
            touching_steps += 1;
        }
        // Only the west wall is touched.
        for (k, p) in samples.iter().enumerate() {
            if k != west {
                assert!(!p.touching, "{p:?}");
            }
        }
    }
    assert!(touching_steps > 1000, "{touching_steps}");
    let x = w.robot_state(0).position_m.x;
    assert!((x - 0.15).abs() < 0.01, "robot at x = {x}");
    let p = w.pair_samples()[west];
    assert_eq!(p.kind, PairKind::RobotWall);
    assert!(
        p.surface_distance_m <= 1e-6 && p.surface_distance_m > -0.01,
        "{p:?}"
    );
}

#[test]
fn robot_pushed_into_a_robot_registers_contact() {
    let s = scenario(
        r#"
        name = "robots"
        duration_s = 10.0
        pool = { kind = "open" }
        [[robots]]
        start_m = [0.0, 0.0, -0.5]
        [[robots]]
        start_m = [0.6, 0.02, -0.5]
        "#,
    );
    let mut w = World::new(&s);
    let mut n = 0;
    let mut first_touch = None;
    for k in 0..2000 {
        let samples = tick(&mut w, &mut n, &[(Vector3::new(1.0, 0.0, 0.0), 0.0)], &[]);
        let p = samples[0];
        assert_eq!(p.kind, PairKind::RobotRobot);
        if p.touching && first_touch.is_none() {
            first_touch = Some(k);
            assert!(p.centre_distance_m < 0.3 + 1e-3, "{p:?}");
        }
    }
    assert!(first_touch.is_some(), "never touched");
    // The struck robot was pushed along.
    assert!(w.robot_state(1).position_m.x > 0.7);
}

#[test]
fn obstacle_sweeps_a_robot_aside() {
    let s = scenario(
        r#"
        name = "sweep"
        duration_s = 10.0
        pool = { kind = "open" }
        [[robots]]
        start_m = [1.0, 0.0, -0.5]
        [[obstacles]]
        radius_m = 0.2
        shape = "cylinder"
        height_m = 0.6
        path = { start_m = [0.0, 0.0, -0.5], end_m = [3.0, 0.0, -0.5], speed_mps = 0.15 }
        "#,
    );
    let mut w = World::new(&s);
    let mut n = 0;
    let mut touched = false;
    for _ in 0..2000 {
        touched |= tick(&mut w, &mut n, &[], &[])[0].touching;
    }
    assert!(touched);
    assert!(
        w.robot_state(0).position_m.x > 1.3,
        "{:?}",
        w.robot_state(0)
    );
}

#[test]
fn pair_distance_matches_sphere_sphere() {
    let s = scenario(
        r#"
        name = "distance"
        duration_s = 1.0
        pool = { kind = "open" }
        [[robots]]
        start_m = [0.1, -0.2, -0.5]
        [[robots]]
        start_m = [0.9, 0.4, -0.8]
        plant = { collision_radius_m = 0.2 }
        [[obstacles]]
        radius_m = 0.12
        path = { start_m = [-0.5, 0.3, -0.1], end_m = [-0.5, 0.3, -0.1], speed_mps = 0.0 }
        "#,
    );
    let mut w = World::new(&s);
    let mut n = 0;
    let samples: Vec<shoal::world::PairSample> = tick(&mut w, &mut n, &[], &[]).to_vec();
    let (p0, p1, q) = (
        Vector3::<f64>::new(0.1, -0.2, -0.5),
        Vector3::new(0.9, 0.4, -0.8),
        Vector3::new(-0.5, 0.3, -0.1),
    );
    let rr = samples[w.robot_pair_index(0, 1).unwrap()];
    let d = (p1 - p0).norm();
    assert!((rr.centre_distance_m - d).abs() < 1e-6);
    assert!((rr.surface_distance_m - (d - 0.35)).abs() < 1e-5, "{rr:?}");
    assert!(!rr.touching);
    let ro = samples[w.robot_obstacle_index(1, 0).unwrap()];
    let d = (q - p1).norm();
    assert!((ro.surface_distance_m - (d - 0.32)).abs() < 1e-5, "{ro:?}");
    // Overlapping balls report touching and a negative (penetration) distance (a scenario
    // cannot start them overlapping: the robot is put there).
    let s = scenario(
        r#"
        name = "overlap"
        duration_s = 1.0
        pool = { kind = "open" }
        [[robots]]
        start_m = [0.0, 0.0, -0.5]
        [[robots]]
        start_m = [1.0, 0.0, -0.5]
        "#,
    );
    let mut w = World::new(&s);
    w.set_robot_position(1, &Vector3::new(0.25, 0.0, -0.5));
    let p = w.pair_samples()[0];
    assert!(p.touching);
    assert!((p.surface_distance_m + 0.05).abs() < 1e-5, "{p:?}");
}
