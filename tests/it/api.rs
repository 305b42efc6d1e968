//! The public stepping API: the contract program, the custom-controller example, and
//! what a user relies on — snapshots that step on to the same bytes, direct commands, errors.

use shoal::control::{Command, ControlInput, ControlOutput, ControlStatus, Controller};
use shoal::{Model, RunStatus, SimError, Simulation, Summary};

mod contract {
    include!("../../examples/contract/stepping_api.rs");
    pub fn run() -> Result<(), Box<dyn std::error::Error>> {
        main()
    }
}

#[allow(dead_code)] // its `main` is the example's
#[path = "../../examples/custom_controller.rs"]
mod custom_controller;

#[test]
fn the_stepping_api_contract_passes_as_written() {
    contract::run().unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn the_custom_controller_example_removes_the_current_offset() {
    custom_controller::run().unwrap_or_else(|e| panic!("{e}"));
}

use crate::deterministic_summary as deterministic;

/// Every body's state after every step, and the final summary.
fn run_to_end(sim: &mut Simulation) -> (Vec<String>, serde_json::Value) {
    let mut states = Vec::new();
    while !sim.finished() {
        sim.step().unwrap_or_else(|e| panic!("{e}"));
        states.push(format!("{:?}", sim.state()));
    }
    (states, deterministic(&sim.summary()))
}

fn pool(overrides: &[(&str, &str)]) -> Model {
    Model::load("scenarios/pool_formation.toml", overrides).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_restored_snapshot_steps_on_to_the_same_bytes_with_noisy_sensing_and_the_qp() {
    let model = pool(&[("sensing.mode", "noisy"), ("duration_s", "12")]);
    let mut original = Simulation::new(&model).unwrap();
    while original.time_s() < 5.0 {
        original.step().unwrap();
    }
    let snapshot = original.snapshot();
    let (after, summary) = run_to_end(&mut original);
    let mut copy = Simulation::new(&model).unwrap();
    copy.step().unwrap(); // wherever it is, restoring takes it back
    copy.restore(snapshot.clone()).unwrap();
    assert_eq!(run_to_end(&mut copy), (after.clone(), summary.clone()));
    // Restoring into the original itself goes back in time.
    original.restore(snapshot).unwrap();
    assert_eq!(run_to_end(&mut original), (after, summary));
}

#[test]
fn a_restored_snapshot_steps_on_to_the_same_bytes_in_camera_mode() {
    // The CPU ray caster keeps this quick; the renderer is a resource, not state, either way.
    let model = pool(&[
        ("duration_s", "3"),
        ("sensing.camera.renderer", "raycast"),
        ("sensing.camera.width_px", "256"),
        ("sensing.camera.height_px", "256"),
    ]);
    let mut original = Simulation::new(&model).unwrap();
    while original.time_s() < 1.0 {
        original.step().unwrap();
    }
    let snapshot = original.snapshot();
    let (after, summary) = run_to_end(&mut original);
    assert!(summary["tracker"]["frames"].as_u64().unwrap() > 20);
    let mut copy = Simulation::new(&model).unwrap();
    copy.restore(snapshot).unwrap();
    assert_eq!(run_to_end(&mut copy), (after, summary));
    assert!(copy.camera_frame().is_some_and(|f| f.width() == 256));
}

#[test]
fn a_snapshot_of_another_scenario_is_refused() {
    let a = Simulation::new(&pool(&[("sensing.mode", "truth")])).unwrap();
    let mut b = Simulation::new(&pool(&[("sensing.mode", "truth"), ("seed", "9")])).unwrap();
    assert!(matches!(
        b.restore(a.snapshot()),
        Err(SimError::SnapshotMismatch { .. })
    ));
}

#[test]
fn reset_with_a_seed_is_a_fresh_run_of_that_seed() {
    let model = pool(&[("sensing.mode", "noisy"), ("duration_s", "3")]);
    let mut sim = Simulation::new(&model).unwrap();
    let first = run_to_end(&mut sim);
    sim.reset(Some(8)).unwrap();
    assert_eq!(sim.time_s(), 0.0);
    let reseeded = run_to_end(&mut sim);
    let mut fresh = Simulation::new(&model.with_seed(8).unwrap()).unwrap();
    assert_eq!(reseeded, run_to_end(&mut fresh));
    assert_ne!(first, reseeded);
    sim.reset(None).unwrap();
    assert_eq!(run_to_end(&mut sim), reseeded);
}

#[test]
fn direct_commands_drive_a_robot_and_bad_ones_are_refused() {
    let model = pool(&[("sensing.mode", "truth"), ("duration_s", "4")]);
    let mut sim = Simulation::new(&model).unwrap();
    let push = Command {
        force_n: nalgebra::Vector3::new(0.0, -0.6, 0.0),
        torque_z_nm: 0.0,
    };
    sim.set_command("robot-1", push).unwrap();
    let bad = Command {
        force_n: nalgebra::Vector3::new(f64::NAN, 0.0, 0.0),
        torque_z_nm: 0.0,
    };
    assert!(matches!(
        sim.set_command("robot-1", bad),
        Err(SimError::BadCommand { .. })
    ));
    assert!(matches!(
        sim.set_command("robot-9", push),
        Err(SimError::UnknownRobot { .. })
    ));
    let y0 = sim.state().robots[0].position_m.y;
    while !sim.finished() {
        sim.step().unwrap();
    }
    let last = sim.last_step().unwrap();
    assert_eq!(
        last.commands[0], push,
        "the command reaches the step record"
    );
    assert!(
        sim.state().robots[0].position_m.y < y0 - 0.2,
        "pushed along −y"
    );
    assert!(matches!(sim.step(), Err(SimError::Finished { .. })));
}

#[test]
fn an_observation_is_what_the_controller_sees() {
    let model = pool(&[("sensing.mode", "truth")]);
    let mut sim = Simulation::new(&model).unwrap();
    for _ in 0..10 {
        sim.step().unwrap();
    }
    let obs = sim.observation("robot-2").unwrap();
    assert_eq!(obs.t_s, sim.time_s());
    assert_eq!(obs.robot.position_m, sim.state().robots[1].position_m);
    // The built-in MOAC-AMPC asks for Np = 20 steps: 21 samples from k = 0.
    assert_eq!(obs.reference.position_m.len(), 21);
    // One obstacle and the other robot.
    assert_eq!(obs.neighbours.len(), 2);
    assert!(obs.neighbours[1].is_robot);
    assert_eq!(
        sim.observation_with_horizon("robot-2", 3)
            .unwrap()
            .reference
            .position_m
            .len(),
        4
    );
    assert!(sim.observation("nobody").is_err());
}

/// A controller that fails at its third step.
#[derive(Clone)]
struct FailsAtThird(u32);
impl Controller for FailsAtThird {
    fn horizon(&self) -> usize {
        0
    }
    fn step(&mut self, _input: &ControlInput<'_>) -> ControlOutput {
        self.0 += 1;
        let mut out = ControlOutput::from_command(Command::default());
        if self.0 == 3 {
            out.status = ControlStatus::Error("the user's code raised".to_string());
        }
        out
    }
}

#[test]
fn a_controller_that_fails_ends_the_run_as_failed() {
    let model = pool(&[("sensing.mode", "truth")]);
    let mut sim = Simulation::new(&model).unwrap();
    sim.set_controller("robot-2", Box::new(FailsAtThird(0)))
        .unwrap();
    sim.step().unwrap();
    sim.step().unwrap();
    let err = sim.step().unwrap_err();
    assert!(
        matches!(&err, SimError::Controller { robot, message } if robot == "robot-2" && message.contains("raised")),
        "{err}"
    );
    assert!(matches!(sim.step(), Err(SimError::Failed(_))));
    let s = sim.summary();
    assert_eq!(s.status, RunStatus::Failed);
    assert!(s.stop_reason.unwrap().contains("robot-2"));
    assert_eq!(s.control_steps, 2);
}

#[test]
fn the_summary_reads_back_through_its_own_type() {
    let model = pool(&[("sensing.mode", "truth"), ("duration_s", "2")]);
    let mut sim = Simulation::new(&model).unwrap();
    while !sim.finished() {
        sim.step().unwrap();
    }
    let s = sim.summary();
    let back = Summary::from_json(&serde_json::to_string_pretty(&s).unwrap()).unwrap();
    assert_eq!(back, s);
    let p = s.provenance.unwrap();
    assert_eq!(p.scenario_sha256, model.hash());
    assert_eq!(p.scenario_sha256.len(), 64);
}

#[test]
fn drawing_a_frame_now_changes_nothing_in_the_run() {
    let model = pool(&[
        ("sensing.mode", "truth"),
        ("duration_s", "1"),
        ("sensing.camera.renderer", "raycast"),
        ("sensing.camera.width_px", "96"),
        ("sensing.camera.height_px", "64"),
    ]);
    let mut drawn = Simulation::new(&model).unwrap();
    let mut plain = Simulation::new(&model).unwrap();
    let first = drawn.draw_frame().unwrap();
    assert_eq!(first.dimensions(), (96, 64));
    assert_eq!(
        drawn.draw_frame().unwrap(),
        first,
        "the same scene, the same frame"
    );
    drawn.step().unwrap();
    plain.step().unwrap();
    drawn.draw_frame().unwrap();
    assert!(
        drawn.camera_frame().is_none(),
        "a viewer's frame is not the run's"
    );
    assert_eq!(run_to_end(&mut drawn), run_to_end(&mut plain));
}

#[test]
fn command_limits_bound_the_main_jobs_jets() {
    let model = pool(&[("sensing.mode", "truth")]);
    let limits = shoal::actuation::CommandLimits::of(&model.robots()[0].actuation);
    // Four jets of 1.7 ± 0.4 N canted 15°: 0.69 N in every horizontal direction; tilted by up
    // to 10° together, 4 × 1.7 N × sin 10° = 1.18 N vertically.
    assert!((limits.force_max_n[0] - 0.6928).abs() < 1e-3, "{limits:?}");
    assert_eq!(limits.force_min_n[1], -limits.force_max_n[1]);
    assert!((limits.force_max_n[2] - 1.1808).abs() < 1e-4, "{limits:?}");
    assert!(limits.torque_max_nm > 0.0);
}
