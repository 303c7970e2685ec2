"""Gymnasium's own environment test bodies (tests/envs/test_envs.py and friends in Gymnasium
1.4.0, which skip third-party environments), applied to every id of ours by hand."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_match import check_environments_match
from gymnasium.utils.passive_env_checker import (
    env_render_passive_checker,
    env_reset_passive_checker,
    env_step_passive_checker,
)

import cartpole_rl
from conftest import IDS, make_reference

OURS = [i for i, _ in IDS]


@pytest.mark.parametrize("env_id", OURS)
def test_the_passive_checker_finds_nothing_to_warn_of(env_id):
    env = gym.make(env_id, disable_env_checker=True).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env_reset_passive_checker(env, seed=42)
        for _ in range(50):
            _, _, terminated, truncated, _ = env_step_passive_checker(env, env.action_space.sample())
            if terminated or truncated:
                env_reset_passive_checker(env)
    render = gym.make(env_id, render_mode="rgb_array", disable_env_checker=True).unwrapped
    render.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env_render_passive_checker(render)


@pytest.mark.parametrize("env_id", OURS)
def test_a_rollout_is_determined_by_its_seed(env_id):
    # Gymnasium's test_env_determinism_rollout.
    a, b = gym.make(env_id), gym.make(env_id)
    oa, _ = a.reset(seed=0)
    ob, _ = b.reset(seed=0)
    a.action_space.seed(0)
    assert oa.tobytes() == ob.tobytes()
    for _ in range(300):
        action = a.action_space.sample()
        ra, rb = a.step(action), b.step(action)
        assert ra[0].tobytes() == rb[0].tobytes() and ra[1:4] == rb[1:4]
        if ra[2] or ra[3]:
            a.reset(seed=1)
            b.reset(seed=1)


@pytest.mark.parametrize("env_id,reference_id", IDS)
def test_gymnasiums_environment_match_against_the_reference(env_id, reference_id):
    # check_environments_match steps both with the same seeded random actions and compares
    # every observation, reward and flag; rendering is compared elsewhere (the drawings differ).
    check_environments_match(gym.make(env_id), make_reference(env_id), num_steps=3000, seed=5, skip_render=True)


@pytest.mark.parametrize("env_id", OURS)
def test_every_render_mode_renders(env_id):
    for mode in gym.make(env_id).unwrapped.metadata["render_modes"]:
        env = gym.make(env_id, render_mode=mode)
        env.reset(seed=0)
        frame = env.render()
        if mode == "rgb_array":
            assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        else:
            assert isinstance(frame, str) and frame


@pytest.mark.parametrize("env_id", OURS)
def test_an_action_outside_the_space_is_refused(env_id):
    env = gym.make(env_id, disable_env_checker=True)
    env.reset(seed=0)
    space = env.action_space
    bad = space.n if isinstance(space, gym.spaces.Discrete) else space.high * np.float32(1.5)
    with pytest.raises(ValueError):
        env.step(bad)
    # The refused action changed nothing: the environment steps on as a fresh one would.
    twin = gym.make(env_id, disable_env_checker=True)
    twin.reset(seed=0)
    good = space.sample()
    assert env.step(good)[0].tobytes() == twin.step(good)[0].tobytes()
