//! Write your own controller: a PID law with integral action, flying `single_line.toml` across
//! a steady 0.08 m/s side current, beside the scenario's own PD controller.
//!
//! A controller is any `Clone + Send` type implementing [`Controller`]: it says how far ahead it
//! wants the reference ([`Controller::horizon`]) and turns what the robot's sensing gives it
//! ([`ControlInput`]: its estimate, the reference, its neighbours, the last force) into a
//! world-frame force. The integral of the position error is the controller's own state: a
//! snapshot of the simulation carries it.
//!
//! ```sh
//! cargo run --release --example custom_controller
//! ```

use nalgebra::Vector3;
use shoal::control::{Command, ControlInput, ControlOutput, Controller};
use shoal::{Model, Simulation};

/// PID on the reference's first sample, with a clamped integral (anti-windup).
#[derive(Clone)]
struct Pid {
    kp_npm: f64,
    ki_nspm: f64,
    kd_nspm: f64,
    max_force_n: f64,
    integral_ms: Vector3<f64>,
}

impl Pid {
    fn new() -> Self {
        Self {
            kp_npm: 4.0,
            ki_nspm: 1.0,
            kd_nspm: 6.0,
            max_force_n: 1.5,
            integral_ms: Vector3::zeros(),
        }
    }
}

impl Controller for Pid {
    fn horizon(&self) -> usize {
        0
    }

    fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        let error_m = input.reference.position_m[0] - input.robot.position_m;
        let error_mps = input.reference.velocity_mps[0] - input.robot.velocity_mps;
        // Integrate only while the force is not saturated by the integral itself.
        let limit_ms = self.max_force_n / self.ki_nspm;
        self.integral_ms =
            (self.integral_ms + error_m * input.period_s).map(|v| v.clamp(-limit_ms, limit_ms));
        let force_n =
            (error_m * self.kp_npm + self.integral_ms * self.ki_nspm + error_mps * self.kd_nspm)
                .map(|f| f.clamp(-self.max_force_n, self.max_force_n));
        ControlOutput::from_command(Command {
            force_n,
            torque_z_nm: 0.0,
        })
    }
}

/// The robot's distance from its goal over the last `seconds` of the run, m (mean).
fn settled_error_m(sim: &mut Simulation, seconds: f64) -> Result<f64, shoal::SimError> {
    let goal_m = sim.model().robots()[0]
        .reference
        .end_m
        .map(Vector3::from)
        .unwrap_or_default();
    let (mut sum, mut n) = (0.0, 0);
    while !sim.finished() {
        sim.step()?;
        if sim.time_s() > sim.model().duration_s() - seconds {
            sum += (sim.state().robots[0].position_m - goal_m).norm();
            n += 1;
        }
    }
    Ok(sum / f64::from(n.max(1)))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    run()
}

/// The example (the tests run it too).
pub fn run() -> Result<(), Box<dyn std::error::Error>> {
    let current = [
        ("currents.steady.velocity_mps", "[0.0, 0.08, 0.0]"),
        ("duration_s", "40"),
    ];
    let model = Model::load("scenarios/single_line.toml", &current)?;

    let mut builtin = Simulation::new(&model)?;
    let pd_error_m = settled_error_m(&mut builtin, 10.0)?;

    let mut mine = Simulation::new(&model)?;
    mine.set_controller("robot-1", Box::new(Pid::new()))?;
    let pid_error_m = settled_error_m(&mut mine, 10.0)?;

    println!("steady 0.08 m/s side current, distance from the goal over the last 10 s:");
    println!("  built-in PD        {:.3} m", pd_error_m);
    println!("  your PID           {:.3} m", pid_error_m);
    let s = mine.summary();
    println!(
        "  your PID: tracking RMSE {:.3} m, effort {:.1} N s, contacts {}",
        s.robots[0].tracking_rmse_m, s.robots[0].control_effort_ns, s.contacts
    );
    // Integral action removes the steady offset the current leaves under proportional control.
    assert!(
        pid_error_m < pd_error_m,
        "the integral should remove the offset"
    );
    Ok(())
}
