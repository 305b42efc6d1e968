import numpy as np, gymnasium as gym, shoal
from gymnasium.utils.env_checker import check_env

sim = shoal.Simulation("scenarios/pool_formation.toml", overrides={"sensing.mode": "truth"}, seed=3)
while not sim.finished:
    sim.step()
s = sim.summary()
assert s["contacts"] == 0 and len(s["robots"]) == 2

def hold_still(obs):                      # a user's controller in Python
    return np.zeros(3), 0.0
mine = shoal.Simulation("scenarios/pool_formation.toml", overrides={"sensing.mode": "truth"}, seed=3)
mine.set_controller("robot-1", hold_still)
mine.step(50)
assert np.linalg.norm(mine.state()["velocity_mps"][0]) < 0.2

cam = shoal.Simulation("scenarios/pool_formation.toml")
cam.step()
img = cam.camera_frame()
assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3

try:
    shoal.Simulation("scenarios/pool_formation.toml", overrides={"robots[0].start_m": "[-5, 0, -0.4]"})
    raise SystemExit("a robot outside the pool was accepted")
except shoal.ScenarioError as e:
    assert "robots[0].start_m" in str(e)

env = gym.make("shoal/PoolFormation-v0")
check_env(env.unwrapped)
obs, info = env.reset(seed=0)
obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
assert env.observation_space.contains(obs2) and np.isfinite(reward)
print("ok")
