//! The body of shoal's fuzz target (`fuzz/fuzz_targets/load.rs`, `cargo +nightly fuzz run
//! load`) and of the test that replays its corpus: load any bytes as a scenario with `--set`
//! overrides, and when they load, compile and step the run a little, checking that everything
//! it reports is finite. Not an API: it panics (what a fuzzer looks for) when shoal breaks a
//! promise.

use crate::model::Model;
use crate::scenario::Override;
use crate::sim::Simulation;

/// Control steps a loaded input is stepped (enough to reach every stage of a step).
pub const FUZZ_STEPS: u64 = 20;

/// Split a fuzz input into its override lines (leading lines `--set PATH=VALUE`) and the
/// scenario text (the rest).
pub fn split_input(data: &[u8]) -> (String, Vec<String>) {
    let text = String::from_utf8_lossy(data);
    let mut sets = Vec::new();
    let mut rest = text.as_ref();
    while let Some(line) = rest.strip_prefix("--set ") {
        let (set, tail) = line.split_once('\n').unwrap_or((line, ""));
        sets.push(set.to_string());
        rest = tail;
    }
    (rest.to_string(), sets)
}

/// Load `data` ([`split_input`]) and, when it loads, step it [`FUZZ_STEPS`] control steps on
/// ground truth or noisy sensing (the camera is drawn by the CPU ray caster at 64 × 64 px).
/// Panics when loading or stepping panics, or when a loaded run reports a non-finite number.
/// Returns whether the input loaded.
pub fn load_and_step(data: &[u8]) -> bool {
    let (text, sets) = split_input(data);
    let mut overrides: Vec<Override> = sets.iter().filter_map(|s| s.parse().ok()).collect();
    let Ok(model) = Model::from_toml(&text, "fuzz", &overrides) else {
        return false;
    };
    // Small and CPU-only: the fuzzer explores the scenario, not the GPU stack.
    for (path, value) in [
        ("sensing.camera.renderer", "raycast"),
        ("sensing.camera.width_px", "64"),
        ("sensing.camera.height_px", "64"),
    ] {
        overrides.push(Override {
            path: path.to_string(),
            value: value.to_string(),
        });
    }
    let model = Model::from_toml(&text, "fuzz", &overrides).unwrap_or(model);
    let Ok(mut sim) = Simulation::new(&model) else {
        return true;
    };
    for _ in 0..FUZZ_STEPS {
        if sim.finished() || sim.step().is_err() {
            break;
        }
        if let Some(r) = sim.last_step() {
            for s in r.robots.iter().chain(&r.obstacles) {
                assert!(
                    s.position_m
                        .iter()
                        .chain(s.velocity_mps.iter())
                        .all(|v| v.is_finite())
                        && s.yaw_rad.is_finite(),
                    "a non-finite state was recorded: {s:?}"
                );
            }
        }
    }
    let summary = sim.summary();
    let json = serde_json::to_value(&summary).unwrap_or_default();
    assert!(
        crate::summary::Summary::from_json(&json.to_string()).is_ok(),
        "the summary does not read back (a non-finite number became null): {json}"
    );
    true
}
