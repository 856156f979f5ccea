"""The gymnasium interface passes the env checker and runs an episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401  (registers the env id)
from sim.bev import TARGET, VEHICLE
from sim.env import ENV_ID, PSSParkingEnv


def test_check_env():
    check_env(PSSParkingEnv(), skip_render_check=True)


def test_registered_and_episode():
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=3, options={"slot": "2-9", "pose": 0})
    assert obs["bev"].shape == (200, 200) and info["frames"] == 30
    assert (obs["bev"] == TARGET).any() and (obs["bev"] == VEHICLE).any()
    # target 7 m ahead, 5.3 m to the left: facing +y, the +x side (row 2) is on the left
    tp = obs["target_point"]
    assert np.allclose(tp[:2], [7.0, -5.3], atol=1e-4)
    total = 0
    for _ in range(5):
        obs, _r, term, _trunc, info = env.step(np.array([0.4, 0.0, 0.0, 0.0], np.float32))
        total += 1
        assert not term
    assert info["frames"] == 30 + 3 * total
    assert obs["ego_motion"][0] > 0.0
    env.close()


def test_non_finite_actions_are_the_failsafe_command():
    """Issue 12: NaN went through np.clip into the pose and a NaN reverse flag became False."""
    import pytest

    env = PSSParkingEnv()
    env.reset(seed=3, options={"slot": "2-9", "pose": 0})
    for _ in range(3):
        env.step(np.array([0.5, 0.0, 0.0, 0.0]))
    for bad in ([np.nan, 0, 0, 0], [0.5, 0, np.inf, 0], [0.5, 0, 0, np.nan], [None, 0, 0, 0], ["x", 0, 0, 0],
                [[1, 2], 3, 4, 5]):
        obs, _r, _t, _tr, info = env.step(bad)
        assert info["action_failsafe"] is True
        assert np.isfinite(obs["ego_motion"]).all() and np.isfinite(obs["target_point"]).all()
    obs, _r, _t, _tr, info = env.step(np.array([0.0, 0.0, 0.0, 0.0]))
    assert info["action_failsafe"] is False
    assert abs(float(obs["ego_motion"][0])) < 0.5  # five ticks of full brake stopped the car
    for wrong in ([0.1, 0.2], np.zeros((2, 4)), 0.5):
        with pytest.raises(ValueError, match="action must"):
            env.step(wrong)
