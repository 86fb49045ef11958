"""The env's camera option: detections in the observation (paper eqs 1-8)."""

import math

import numpy as np
import pytest

import acodwa_env

pytest.importorskip("cv2")


def _env(**kw):
    return acodwa_env.parallel_env(
        n_robots=2, perception={"enabled": True, **kw},
        tasks={"starts": [(1.0, 0.9, 0.0), (4.0, 0.9, math.pi)],
               "goals": [(29.5, 29.5), (0.5, 29.5)]},
    )  # fmt: skip


def test_camera_detects_robot_ahead_inside_space():
    env = _env()
    obs, _ = env.reset(seed=0)
    for a, o in obs.items():
        assert env.observation_space(a).contains(o)
    det = obs["robot_0"]["detections"]
    assert det[0, -1] == 1.0 and det[1:, -1].sum() == 0  # exactly one detection
    # the other robot's near face is 2.65 m ahead, its centre 3.0 m
    assert 2.5 < det[0, 0] < 3.1
    assert abs(det[0, 1]) < 0.05
    assert det[0, 2] == 1.0  # classified as a robot


def test_camera_every_n_steps_holds_detections():
    env = _env(every=3)
    env.reset(seed=0)
    stop = {a: np.array([-1.0, 0.0], np.float32) for a in env.possible_agents}
    first, *_ = env.step(stop)
    second, *_ = env.step(stop)
    np.testing.assert_array_equal(first["robot_0"]["detections"], second["robot_0"]["detections"])


def test_flat_observation_includes_detections():
    env = acodwa_env.parallel_env(n_robots=2, observation="flat", perception={"enabled": True})
    obs, _ = env.reset(seed=0)
    assert obs["robot_0"].shape == (32 + 8 + 8 * 6,)
    assert env.observation_space("robot_0").contains(obs["robot_0"])
