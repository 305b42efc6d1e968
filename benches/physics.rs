//! The physics step: its accuracy against closed forms for a few dt, then its cost.
//!
//! `cargo bench --bench physics` first prints the dt error table of `src/world/mod.rs`'s module
//! docs (stopping distance of a coasting default robot and terminal speed under 1 N, against
//! `hydro::stopping_distance_m` and `hydro::terminal_speed_mps`), then criterion's estimate of
//! one physics step of 3 robots and 1 obstacle in a pool (pair and wall samples included).
//! `-- --table-only` prints the table alone; `-- --quick` shortens criterion.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::Criterion;
use nalgebra::Vector3;
use shoal::hydro::{stopping_distance_m, terminal_speed_mps};
use shoal::world::World;
use shoal::Model;

/// Default plant: m + m_a = 10 kg, D_l = 2 / 2 / 3, D_nl = 18 / 18 / 30.
const M: f64 = 10.0;
const B_XY: f64 = 2.0;
const C_XY: f64 = 18.0;

fn scenario(text: &str) -> Model {
    Model::from_toml(text, "physics.toml", &[]).unwrap_or_else(|e| panic!("bench scenario: {e}"))
}

fn world(model: &Model) -> World {
    World::new(model)
}

/// One physics step of `w`, which has taken `n` steps so far (the simulation's clock does this
/// in a run); returns the number of touching pairs.
fn tick(
    w: &mut World,
    n: &mut u64,
    wrenches: &[(Vector3<f64>, f64)],
    currents: &[Vector3<f64>],
) -> usize {
    let dt = w.dt_s();
    let (t0, t1) = (*n as f64 * dt, (*n + 1) as f64 * dt);
    *n += 1;
    w.step(t0, t1, wrenches, currents)
        .iter()
        .filter(|p| p.touching)
        .count()
}

/// One robot in open water, heading +x, physics step `dt`.
fn open_robot(dt: f64) -> Model {
    scenario(&format!(
        r#"
        name = "physics"
        duration_s = 100.0
        physics_dt_s = {dt}
        pool = {{ kind = "open" }}
        [[robots]]
        start_m = [0.0, 0.0, -0.5]
        yaw_rad = 0.0
        "#
    ))
}

/// Coast from `v0` along x until v < 1e-4 m/s; total distance including the linear tail.
fn coast_distance(dt: f64, v0: f64) -> f64 {
    let mut w = world(&open_robot(dt));
    let mut n = 0;
    let start = w.robot_state(0).position_m;
    w.set_robot_velocity(0, &(Vector3::x() * v0), 0.0);
    for _ in 0..10_000_000 {
        tick(&mut w, &mut n, &[], &[]);
        let v = w.robot_state(0).velocity_mps.norm();
        if v < 1e-4 {
            let travelled = (w.robot_state(0).position_m - start).x;
            // Below 1e-4 m/s the quadratic term is negligible: the rest is m v / b.
            return travelled + M * v / B_XY;
        }
    }
    panic!("dt {dt}, v0 {v0}: never stopped");
}

/// The table of the world's module docs: stopping distance and terminal speed against dt.
fn dt_error_table() {
    println!("| dt (s) | v0 = 0.5 m/s | v0 = 1.0 m/s | F = 1 N terminal |");
    for dt in [0.01, 0.005, 0.002] {
        let mut row = format!("| {dt} |");
        for v0 in [0.5, 1.0] {
            let exact = stopping_distance_m(M, B_XY, C_XY, v0);
            let got = coast_distance(dt, v0);
            row += &format!(" {got:.5} m ({:+.3} %) |", 100.0 * (got - exact) / exact);
        }
        let mut w = world(&open_robot(dt));
        let mut n = 0;
        for _ in 0..(40.0 / dt) as usize {
            tick(&mut w, &mut n, &[(Vector3::new(1.0, 0.0, 0.0), 0.0)], &[]);
        }
        let exact = terminal_speed_mps(B_XY, C_XY, 1.0);
        let v = w.robot_state(0).velocity_mps.x;
        row += &format!(" {:+.4} % |", 100.0 * (v - exact) / exact);
        println!("{row}");
    }
}

/// 3 robots pushed along x and an obstacle bouncing across their lane, in the default pool.
fn three_robots_one_obstacle() -> Model {
    scenario(
        r#"
        name = "cost"
        duration_s = 100.0
        [[robots]]
        start_m = [0.5, 0.5, -0.5]
        [[robots]]
        start_m = [0.5, 1.1, -0.5]
        [[robots]]
        start_m = [0.5, 1.7, -0.5]
        [[obstacles]]
        radius_m = 0.15
        path = { start_m = [3.0, 1.1, -0.5], end_m = [0.3, 1.1, -0.5], speed_mps = 0.1, at_end = "bounce" }
        "#,
    )
}

fn main() {
    dt_error_table();
    if std::env::args().any(|a| a == "--table-only") {
        return;
    }

    let s = three_robots_one_obstacle();
    let wrenches = vec![(Vector3::new(0.3, 0.0, 0.0), 0.0); 3];
    let currents = vec![Vector3::new(0.01, 0.0, 0.0); 3];
    let mut c = Criterion::default().configure_from_args();
    c.bench_function("physics_step_pool_3_robots_1_obstacle", |b| {
        // Every sample starts from the same state: a fresh world after 1000 steps (5 s).
        b.iter_custom(|iters| {
            let mut w = world(&s);
            let mut n = 0;
            for _ in 0..1000 {
                tick(&mut w, &mut n, &wrenches, &currents);
            }
            let t = Instant::now();
            let mut touching = 0usize;
            for _ in 0..iters {
                touching += tick(black_box(&mut w), &mut n, &wrenches, &currents);
            }
            let elapsed: Duration = t.elapsed();
            black_box(touching);
            elapsed
        })
    });
    c.final_summary();
}
