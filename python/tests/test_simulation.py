"""shoal.Simulation and shoal.run: every call, and the bad inputs each refuses."""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path
from typing import Any, Dict, List, Tuple

import numpy as np
import pytest
from numpy.typing import NDArray

import shoal
from conftest import POOL, ROOT, TRUTH


def deterministic(summary: Dict[str, Any]) -> Dict[str, Any]:
    """A summary without its wall-clock and provenance fields."""
    s: Dict[str, Any] = json.loads(json.dumps(summary))
    for key in ("wall_time_s", "real_time_factor", "provenance", "frames_written"):
        s.pop(key, None)
    for r in s["robots"]:
        r["qp"].pop("p50_us", None)
        r["qp"].pop("p99_us", None)
    return s


def trace(sim: shoal.Simulation) -> List[bytes]:
    """Every body's state after every remaining step, as bytes."""
    out = []
    while not sim.finished:
        sim.step()
        st = sim.state()
        out.append(st["position_m"].tobytes() + st["velocity_mps"].tobytes() + st["yaw_rad"].tobytes())
    return out


def short(**extra: str) -> Dict[str, str]:
    return {**TRUTH, "duration_s": "3", **extra}


# --- construction -------------------------------------------------------------------------


def test_a_simulation_starts_at_zero_with_the_scenarios_bodies() -> None:
    sim = shoal.Simulation(POOL, overrides=TRUTH, seed=3)
    assert sim.time_s == 0.0 and not sim.finished and sim.control_steps == 0
    assert sim.robot_ids == ["robot-1", "robot-2"]
    assert sim.obstacle_ids == ["obstacle-1"]
    assert sim.seed == 3 and sim.name == "pool_formation"
    assert sim.control_period_s == pytest.approx(0.1) and sim.duration_s == 40.0
    assert sim.frame_source is None, "truth sensing starts no camera"
    assert "pool_formation" in repr(sim)


def test_overrides_take_python_values_as_toml() -> None:
    sim = shoal.Simulation(
        POOL,
        overrides={
            "sensing.mode": "truth",
            "duration_s": 2,
            "control_period_s": 0.05,
            "robots[0].start_m": np.array([0.4, 1.6, -0.3]),
            "robots[1].start_m": (0.4, 0.7, -0.3),
            "currents.wakes.gain": np.float64(0.1),
        },
    )
    assert sim.duration_s == 2.0 and sim.control_period_s == pytest.approx(0.05)
    np.testing.assert_allclose(sim.state()["position_m"][0], [0.4, 1.6, -0.3], atol=1e-6)
    np.testing.assert_allclose(sim.state()["position_m"][1], [0.4, 0.7, -0.3], atol=1e-6)


def test_a_bad_scenario_file_raises_the_clis_located_message() -> None:
    with pytest.raises(shoal.ScenarioError) as e:
        shoal.Simulation("tests/bad/unknown_field.toml")
    assert str(e.value) == (
        "tests/bad/unknown_field.toml:8:1: obstacles[0].raduis_m: unknown field `raduis_m`, "
        "did you mean `radius_m`?"
    )
    assert isinstance(e.value, ValueError)


def test_a_missing_file_and_a_bad_override_raise_scenario_errors() -> None:
    with pytest.raises(shoal.ScenarioError, match="no_such.toml"):
        shoal.Simulation("scenarios/no_such.toml")
    with pytest.raises(shoal.ScenarioError, match="sensing.mode"):
        shoal.Simulation(POOL, overrides={"sensing.mode": "telepathy"})
    with pytest.raises(shoal.ScenarioError, match="robots"):
        shoal.Simulation(POOL, overrides={"robots[0].start_m": "[1, 2"})
    with pytest.raises(TypeError, match="dict"):
        shoal.Simulation(POOL, overrides=[("sensing.mode", "truth")])  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="duration_s"):
        shoal.Simulation(POOL, overrides={"duration_s": object()})  # type: ignore[dict-item]


def test_from_toml_runs_scenario_text_and_locates_errors_in_it() -> None:
    text = shoal.builtin_scenario("single_line")
    sim = shoal.Simulation.from_toml(text, "single_line.toml", overrides={"duration_s": 1})
    assert sim.name == "single_line" and sim.duration_s == 1.0
    with pytest.raises(shoal.ScenarioError, match=r"^mine.toml:\d+:\d+: duration_s"):
        shoal.Simulation.from_toml(text.replace("duration_s = ", "duration_s = -"), "mine.toml")


def test_the_builtin_scenarios_are_the_shipped_files() -> None:
    on_disk = sorted(
        str(p.relative_to(ROOT / "scenarios").with_suffix("")) for p in (ROOT / "scenarios").rglob("*.toml")
    )
    assert shoal.builtin_scenarios() == on_disk
    for name in on_disk:
        assert shoal.builtin_scenario(name) == (ROOT / "scenarios" / f"{name}.toml").read_text()
    with pytest.raises(ValueError, match="pool_formation"):
        shoal.builtin_scenario("nope")


# --- stepping -----------------------------------------------------------------------------


def test_step_takes_n_periods_and_stops_at_the_end() -> None:
    sim = shoal.Simulation(POOL, overrides=short())
    assert sim.step() == 1 and sim.time_s == pytest.approx(0.1)
    assert sim.step(5) == 5 and sim.control_steps == 6
    assert sim.step(0) == 0
    assert sim.step(1000) == 24 and sim.finished and sim.time_s == pytest.approx(3.0)
    with pytest.raises(shoal.SimulationError, match="finished"):
        sim.step()
    assert sim.summary()["status"] == "complete"


def test_a_python_stepped_run_is_the_clis_run(tmp_path: Path) -> None:
    sim = shoal.Simulation(POOL, overrides=short(), seed=5)
    while not sim.finished:
        sim.step()
    ran = shoal.run(POOL, tmp_path / "out", overrides=short(), seed=5, plots=False)
    written = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert deterministic(ran) == deterministic(written)
    # The run also films the main job's kept frames (outputs.frames_every), naming the renderer.
    assert ran.pop("camera_renderer") is not None
    assert deterministic(sim.summary()) == deterministic(ran)
    assert (tmp_path / "out" / "trajectory.csv").is_file()
    assert not (tmp_path / "out" / "report.html").exists()


def test_run_writes_the_variants_and_the_plots(tmp_path: Path) -> None:
    s = shoal.run(
        "scenarios/paper/fig07_ampc_vs_mpc.toml", tmp_path, overrides={"duration_s": 1}, plots=True
    )
    names = [v["name"] for v in s["variants"]]
    assert names == ["ampc", "mpc-settled", "mpc-base", "mpc-tuned"]
    assert all((tmp_path / n / "summary.json").is_file() for n in names)
    assert (tmp_path / "report.html").is_file()
    with pytest.raises(shoal.ScenarioError):
        shoal.run("tests/bad/unknown_field.toml", tmp_path / "bad")


def test_state_holds_every_body_robots_first() -> None:
    sim = shoal.Simulation(POOL, overrides=TRUTH)
    sim.step(10)
    st = sim.state()
    assert st["ids"] == ["robot-1", "robot-2", "obstacle-1"]
    assert st["is_robot"].tolist() == [True, True, False]
    assert st["position_m"].shape == (3, 3) and st["velocity_mps"].shape == (3, 3)
    assert st["yaw_rad"].shape == (3,) and st["yaw_rate_radps"].shape == (3,)
    assert st["position_m"].dtype == np.float64
    assert st["t_s"] == sim.time_s
    np.testing.assert_allclose(st["position_m"][0], [0.19, 1.69, -0.3], atol=0.05)


def test_an_observation_is_what_the_controller_sees() -> None:
    sim = shoal.Simulation(POOL, overrides=TRUTH)
    sim.step(10)
    obs = sim.observation("robot-2")
    assert obs["t_s"] == sim.time_s and obs["period_s"] == pytest.approx(0.1)
    # Truth sensing: the estimate is the true state.
    np.testing.assert_array_equal(obs["robot"]["position_m"], sim.state()["position_m"][1])
    # The built-in MOAC-AMPC asks for Np = 20 steps: 21 samples from k = 0.
    assert obs["reference"]["position_m"].shape == (21, 3)
    assert obs["reference"]["velocity_mps"].shape == (21, 3)
    np.testing.assert_array_equal(obs["reference"]["position_m"][0], sim.reference_positions()[1])
    n = obs["neighbours"]
    assert n["ids"] == ("obstacle-1", "robot-1")
    assert n["is_robot"].tolist() == [False, True]
    assert n["position_m"].shape == (2, 3) and n["avoidance_radius_m"].shape == (2,)
    assert obs["avoidance_radius_m"] > 0 and obs["last_force_n"].shape == (3,)
    assert sim.observation("robot-2", horizon=3)["reference"]["position_m"].shape == (4, 3)
    assert sim.reference_positions().shape == (2, 3)


def test_an_unknown_robot_id_is_refused_everywhere() -> None:
    sim = shoal.Simulation(POOL, overrides=TRUTH)
    for call in (
        lambda: sim.observation("robot-9"),
        lambda: sim.set_command("robot-9", [0.0, 0.0, 0.0]),
        lambda: sim.set_controller("robot-9", lambda o: (np.zeros(3), 0.0)),
        lambda: sim.set_controller("robot-9", None),
        lambda: sim.command_limits("robot-9"),
    ):
        with pytest.raises(ValueError, match=r"no robot `robot-9`.*robot-1, robot-2"):
            call()


def test_command_limits_are_the_actuations() -> None:
    sim = shoal.Simulation(POOL, overrides=TRUTH)
    limits = sim.command_limits("robot-1")
    assert limits["force_max_n"][0] == pytest.approx(0.6928, abs=1e-3)
    # Vertically the jets tilt together by up to 10 deg: 4 x 1.7 N x sin(10 deg).
    assert limits["force_max_n"][2] == pytest.approx(1.1808, abs=1e-3) and limits["torque_max_nm"] > 0
    direct = shoal.Simulation("scenarios/single_line.toml").command_limits("robot-1")
    assert direct["force_max_n"].tolist() == [1.5, 1.5, 1.5]


# --- direct commands ----------------------------------------------------------------------


def test_a_direct_command_drives_a_robot_until_changed() -> None:
    sim = shoal.Simulation(POOL, overrides=short())
    y0 = sim.state()["position_m"][0, 1]
    sim.set_command("robot-1", np.array([0.0, -0.6, 0.0]))
    sim.step(20)
    assert sim.state()["position_m"][0, 1] < y0 - 0.05
    np.testing.assert_allclose(sim.observation("robot-1")["last_force_n"], [0.0, -0.6, 0.0])
    sim.set_command("robot-1", [0.2, 0, 0], torque_z_nm=0.01)  # any sequence of 3 numbers
    sim.step()
    np.testing.assert_allclose(sim.observation("robot-1")["last_force_n"], [0.2, 0.0, 0.0])


@pytest.mark.parametrize(
    "force, message",
    [
        (np.zeros(2), r"shape \(3,\)"),
        ([[0.0, 0.0, 0.0]], r"shape \(3,\)"),
        ([0.0, 0.0, 0.0, 0.0], r"shape \(3,\)"),
        ("abc", "3 numbers"),
        ([0.0, float("nan"), 0.0], "not finite"),
        (np.array([np.inf, 0.0, 0.0]), "not finite"),
    ],
)
def test_a_bad_force_is_refused_and_nothing_reaches_the_physics(force: Any, message: str) -> None:
    sim = shoal.Simulation(POOL, overrides=short())
    plain = shoal.Simulation(POOL, overrides=short())
    sim.step(3)
    plain.step(3)
    with pytest.raises(ValueError, match=message):
        sim.set_command("robot-1", force)
    assert trace(sim) == trace(plain)


def test_a_nan_torque_is_refused() -> None:
    sim = shoal.Simulation(POOL, overrides=short())
    with pytest.raises(ValueError, match="not finite"):
        sim.set_command("robot-1", np.zeros(3), float("nan"))


# --- controllers in Python ----------------------------------------------------------------


def pd(obs: shoal.Observation) -> Tuple[NDArray[np.float64], float]:
    """A PD law on the reference sample k = 0."""
    error = obs["reference"]["position_m"][0] - obs["robot"]["position_m"]
    error_v = obs["reference"]["velocity_mps"][0] - obs["robot"]["velocity_mps"]
    force = np.clip(10.0 * error + 8.0 * error_v, -0.6, 0.6)
    return force, 0.0


def test_a_python_controller_flies_a_robot() -> None:
    sim = shoal.Simulation(POOL, overrides={**TRUTH, "duration_s": 15})
    sim.set_controller("robot-1", pd)
    while not sim.finished:
        sim.step()
    s = sim.summary()
    assert s["status"] == "complete"
    assert s["robots"][0]["tracking_rmse_m"] < 0.08
    assert s["robots"][0]["path_length_m"] > 1.0


def test_a_controller_gets_the_horizon_it_asks_for_and_none_restores_the_builtin() -> None:
    seen: List[shoal.Observation] = []

    def record(obs: shoal.Observation) -> Tuple[List[float], float]:
        seen.append(obs)
        return [0.0, 0.0, 0.0], 0.0

    sim = shoal.Simulation(POOL, overrides=short())
    sim.set_controller("robot-2", record, horizon=4)
    sim.step(2)
    assert len(seen) == 2 and seen[0]["t_s"] == 0.0 and seen[1]["t_s"] == pytest.approx(0.1)
    assert seen[1]["reference"]["position_m"].shape == (5, 3)
    assert seen[1]["neighbours"]["ids"] == ("obstacle-1", "robot-1")
    assert sim.observation("robot-2")["reference"]["position_m"].shape == (5, 3)
    sim.set_controller("robot-2", None)
    assert sim.observation("robot-2")["reference"]["position_m"].shape == (21, 3)
    sim.step()
    assert len(seen) == 2


class Boom(Exception):
    pass


def test_an_exception_in_a_controller_comes_out_of_step_as_it_is() -> None:
    calls = []

    def flaky(obs: shoal.Observation) -> Tuple[NDArray[np.float64], float]:
        calls.append(obs["t_s"])
        if len(calls) == 3:
            raise Boom("the user's code failed")
        return np.zeros(3), 0.0

    sim = shoal.Simulation(POOL, overrides=short())
    sim.set_controller("robot-1", flaky)
    with pytest.raises(Boom, match="the user's code failed") as e:
        sim.step(10)
    if sys.version_info >= (3, 11):
        assert "raised by the controller of robot-1 at t = 0.2 s" in e.value.__notes__
    assert sim.control_steps == 2, "the failed step did not happen"
    with pytest.raises(shoal.SimulationError, match="failed earlier"):
        sim.step()
    s = sim.summary()
    assert s["status"] == "failed" and "robot-1" in s["stop_reason"]


def test_a_snapshot_before_a_controllers_failure_restores_a_live_run() -> None:
    def boom(obs: shoal.Observation) -> Tuple[NDArray[np.float64], float]:
        raise Boom()

    sim = shoal.Simulation(POOL, overrides=short())
    sim.step()
    snap = sim.snapshot()
    sim.set_controller("robot-1", boom)
    with pytest.raises(Boom):
        sim.step()
    sim.restore(snap)
    assert sim.step() == 1


@pytest.mark.parametrize(
    "answer, error, message",
    [
        (None, TypeError, "returns"),
        ((np.zeros(3),), TypeError, "returns"),
        ("ab", TypeError, "returns"),
        ((np.zeros(3), "x"), TypeError, "returns"),
        ((np.zeros(4), 0.0), ValueError, r"shape \(3,\)"),
        ((np.array([np.nan, 0, 0]), 0.0), ValueError, "non-finite"),
        ((np.zeros(3), float("inf")), ValueError, "non-finite"),
    ],
)
def test_a_malformed_answer_fails_the_step(answer: Any, error: type, message: str) -> None:
    sim = shoal.Simulation(POOL, overrides=short())
    sim.set_controller("robot-1", lambda obs: answer)
    with pytest.raises(error, match=message):
        sim.step()
    assert sim.summary()["status"] == "failed"


def test_a_controller_must_be_callable() -> None:
    sim = shoal.Simulation(POOL, overrides=short())
    with pytest.raises(TypeError, match="callable"):
        sim.set_controller("robot-1", 42)  # type: ignore[arg-type]


# --- snapshots, reset, threads ------------------------------------------------------------


def test_a_restored_snapshot_steps_on_to_the_same_bytes() -> None:
    overrides = {"sensing.mode": "noisy", "duration_s": "6"}
    sim = shoal.Simulation(POOL, overrides=overrides)
    sim.step(20)
    snap = sim.snapshot()
    assert snap.time_s == pytest.approx(2.0) and "2.000" in repr(snap)
    after = trace(sim)
    summary = deterministic(sim.summary())
    copy = shoal.Simulation(POOL, overrides=overrides)
    copy.step(3)
    copy.restore(snap)
    assert trace(copy) == after and deterministic(copy.summary()) == summary
    sim.restore(snap)  # again, into the original: back in time
    assert sim.time_s == pytest.approx(2.0)
    assert trace(sim) == after


def test_a_snapshot_of_another_scenario_is_refused() -> None:
    a = shoal.Simulation(POOL, overrides=TRUTH)
    b = shoal.Simulation(POOL, overrides=TRUTH, seed=9)
    with pytest.raises(ValueError, match="another scenario"):
        b.restore(a.snapshot())


def test_reset_with_a_seed_is_a_fresh_run_of_that_seed() -> None:
    sim = shoal.Simulation(POOL, overrides={"sensing.mode": "noisy", "duration_s": "2"})
    first = trace(sim)
    sim.reset(seed=8)
    assert sim.time_s == 0.0 and sim.seed == 8
    reseeded = trace(sim)
    fresh = shoal.Simulation(POOL, overrides={"sensing.mode": "noisy", "duration_s": "2"}, seed=8)
    assert trace(fresh) == reseeded and reseeded != first
    sim.reset()
    assert trace(sim) == reseeded


def test_threads_step_simulations_at_once_to_the_same_bytes() -> None:
    seeds = [1, 2, 3, 4]
    alone = [trace(shoal.Simulation(POOL, overrides=short(), seed=s)) for s in seeds]
    together: Dict[int, List[bytes]] = {}

    def work(seed: int) -> None:
        together[seed] = trace(shoal.Simulation(POOL, overrides=short(), seed=seed))

    threads = [threading.Thread(target=work, args=(s,)) for s in seeds]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [together[s] for s in seeds] == alone


def test_a_python_controller_runs_on_a_thread_too() -> None:
    results: List[float] = []

    def work() -> None:
        sim = shoal.Simulation(POOL, overrides=short())
        sim.set_controller("robot-1", pd)
        while not sim.finished:
            sim.step()
        results.append(sim.summary()["robots"][0]["tracking_rmse_m"])

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 2 and results[0] == results[1]


# --- the camera ---------------------------------------------------------------------------


def small_camera(**extra: str) -> Dict[str, str]:
    return {
        "duration_s": "1",
        "sensing.camera.renderer": "raycast",
        "sensing.camera.width_px": "96",
        "sensing.camera.height_px": "64",
        **extra,
    }


def test_camera_frames_are_rgb_arrays() -> None:
    sim = shoal.Simulation(POOL, overrides=small_camera())
    assert sim.camera_frame() is None, "no frame before the first step"
    assert sim.frame_source == "raycast (CPU)"
    sim.step()
    frame = sim.camera_frame()
    assert frame is not None
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
    assert frame.std() > 0


def test_render_draws_now_and_changes_nothing() -> None:
    drawn = shoal.Simulation(POOL, overrides=small_camera(**{"sensing.mode": "truth"}))
    plain = shoal.Simulation(POOL, overrides=small_camera(**{"sensing.mode": "truth"}))
    image = drawn.render()
    assert image.shape == (64, 96, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(drawn.render(), image)
    assert drawn.camera_frame() is None and drawn.frame_source is None
    assert trace(drawn) == trace(plain)
    assert deterministic(drawn.summary()) == deterministic(plain.summary())


def test_film_draws_frames_in_a_truth_run() -> None:
    sim = shoal.Simulation(POOL, overrides=small_camera(**{"sensing.mode": "truth"}))
    assert sim.camera_frame() is None
    sim.film(1)
    sim.step()
    frame = sim.camera_frame()
    assert frame is not None and frame.shape == (64, 96, 3)
