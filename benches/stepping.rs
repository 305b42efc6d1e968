//! The stepping API's cost through Rust: the main job's pool with ground-truth sensing, the
//! whole 40 s run (400 control steps of 20 physics steps) stepped by `Simulation::step`, as
//! `python/bench/steps_per_second.py` steps it through Python (compare the two on one machine).
//!
//! - `builtin`: both robots on the scenario's MOAC-AMPC;
//! - `pd_robot1`: robot-1 on a PD law (the one `python/examples/custom_controller.py` writes in
//!   Python), robot-2 on MOAC-AMPC;
//! - `commands`: both robots driven by a direct command set before every step (what the
//!   Gymnasium environment does).
//!
//! ```sh
//! cargo bench --bench stepping
//! ```

use std::hint::black_box;
use std::time::Duration;

use criterion::Criterion;
use nalgebra::Vector3;
use shoal::control::{Command, ControlInput, ControlOutput, Controller};
use shoal::{Model, Simulation};

/// f = kp (p_ref − p) + kd (v_ref − v), clipped to the jets' 0.69 N.
#[derive(Clone)]
struct Pd;
impl Controller for Pd {
    fn horizon(&self) -> usize {
        0
    }
    fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        let error_m = input.reference.position_m[0] - input.robot.position_m;
        let error_mps = input.reference.velocity_mps[0] - input.robot.velocity_mps;
        let force_n = (error_m * 10.0 + error_mps * 8.0).map(|f| f.clamp(-0.6928, 0.6928));
        ControlOutput::from_command(Command {
            force_n,
            torque_z_nm: 0.0,
        })
    }
}

fn run(model: &Model, setup: impl Fn(&mut Simulation), each_step: impl Fn(&mut Simulation)) {
    let mut sim = Simulation::new(model).unwrap_or_else(|e| panic!("{e}"));
    setup(&mut sim);
    while !sim.finished() {
        each_step(&mut sim);
        sim.step().unwrap_or_else(|e| panic!("{e}"));
    }
    black_box(sim.state());
}

fn main() {
    let model = Model::load(
        "scenarios/pool_formation.toml",
        &[("sensing.mode", "truth")],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut c = Criterion::default()
        .sample_size(10)
        .measurement_time(Duration::from_secs(10))
        .configure_from_args();
    let mut g = c.benchmark_group("pool_truth_40s");
    g.bench_function("builtin", |b| b.iter(|| run(&model, |_| {}, |_| {})));
    g.bench_function("pd_robot1", |b| {
        b.iter(|| {
            run(
                &model,
                |sim| {
                    sim.set_controller("robot-1", Box::new(Pd))
                        .unwrap_or_else(|e| panic!("{e}"))
                },
                |_| {},
            )
        })
    });
    g.bench_function("commands", |b| {
        b.iter(|| {
            run(
                &model,
                |_| {},
                |sim| {
                    for id in ["robot-1", "robot-2"] {
                        let command = Command {
                            force_n: Vector3::new(0.1, 0.0, 0.0),
                            torque_z_nm: 0.0,
                        };
                        sim.set_command(id, command)
                            .unwrap_or_else(|e| panic!("{e}"));
                    }
                },
            )
        })
    });
    g.finish();
    c.final_summary();
}
