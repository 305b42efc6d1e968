//! The swarm family's cost (`scenarios/scale/`): the crossing of 10, 30 and 100 robots, each
//! stepped for the same 20 s of simulated time (200 control steps), so the three times compare
//! directly (the issue's target: 100 robots within 12× the time of 10). The run's own
//! `real_time_factor` in summary.json is the other measure (README, "Swarms").
//!
//! ```sh
//! cargo bench --bench swarm
//! ```

use std::hint::black_box;
use std::time::Duration;

use criterion::Criterion;
use shoal::{Model, Simulation};

fn run(model: &Model) {
    let mut sim = Simulation::new(model).unwrap_or_else(|e| panic!("{e}"));
    while !sim.finished() {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
    }
    black_box(sim.summary());
}

fn main() {
    let mut c = Criterion::default()
        .sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .configure_from_args();
    let mut g = c.benchmark_group("swarm_crossing_20s");
    for n in [10, 30, 100] {
        let model = Model::load(
            format!("scenarios/scale/crossing_{n}.toml"),
            &[("duration_s", "20")],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        g.bench_function(format!("robots_{n}"), |b| b.iter(|| run(&model)));
    }
    g.finish();
    c.final_summary();
}
