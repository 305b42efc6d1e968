use shoal::control::{Command, ControlInput, ControlOutput, Controller};
use shoal::{Model, Simulation};

/// A user's controller: a plain PD law on the first reference sample (Clone, so snapshots can carry it).
#[derive(Clone)]
struct PTracker;
impl Controller for PTracker {
    fn horizon(&self) -> usize { 0 }
    fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        let error_m = input.reference.position_m[0] - input.robot.position_m;
        let force_n = (error_m * 4.0 - input.robot.velocity_mps * 6.0).map(|f| f.clamp(-1.5, 1.5));
        ControlOutput::from_command(Command { force_n, torque_z_nm: 0.0 })
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = Model::load("scenarios/pool_formation.toml", &[("sensing.mode", "truth"), ("seed", "5")])?;
    let mut builtin = Simulation::new(&model)?;
    let mut mine = Simulation::new(&model)?;
    mine.set_controller("robot-1", Box::new(PTracker))?;
    assert!(mine.set_controller("no-such-robot", Box::new(PTracker)).is_err());
    let mut halfway = None;
    while !mine.finished() {
        mine.step()?;
        builtin.step()?;
        if halfway.is_none() && mine.time_s() >= 20.0 { halfway = Some(mine.snapshot()); }
    }
    let (a, b) = (builtin.summary(), mine.summary());
    assert_eq!(a.robots.len(), b.robots.len());
    assert_ne!(a.robots[0].path_length_m, b.robots[0].path_length_m);
    let mut again = Simulation::new(&model)?;
    again.restore(halfway.expect("snapshot at 20 s"))?;
    while !again.finished() { again.step()?; }
    let c = again.summary();
    for (x, y) in b.robots.iter().zip(&c.robots) {
        assert_eq!((x.path_length_m, x.tracking_rmse_m), (y.path_length_m, y.tracking_rmse_m));
    }
    assert_eq!(b.contacts, c.contacts);
    println!("{}", serde_json::to_string_pretty(&b)?);
    Ok(())
}
