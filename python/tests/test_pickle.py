"""Environments pickle and copy: a copy, or an environment unpickled in another process, goes
on bit for bit as the original would, and is independent of it."""

from __future__ import annotations

import copy
import multiprocessing
import pickle

import gymnasium as gym
import numpy as np
import pytest

import cartpole_rl

IDS = sorted(cartpole_rl.TASKS)


def actions_for(env, n, seed=0):
    space = env.action_space
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def rollout(env, actions):
    """Steps `env` with `actions`, resetting after an episode ends, and returns every result."""
    out = []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        out.append((np.asarray(obs).tobytes(), float(reward), bool(terminated), bool(truncated)))
        if terminated or truncated:
            obs, _ = env.reset()
            out.append(np.asarray(obs).tobytes())
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_a_pickled_env_resets_and_steps_as_a_fresh_one(env_id):
    # Gymnasium's own test_pickle_env, applied to our ids.
    env = gym.make(env_id)
    pickled = pickle.loads(pickle.dumps(env))
    a, _ = env.reset(seed=123)
    b, _ = pickled.reset(seed=123)
    assert a.tobytes() == b.tobytes()
    action = env.action_space.sample()
    assert rollout(env, [action]) == rollout(pickled, [action])


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_mid_episode_goes_on_as_the_original_and_apart_from_it(env_id, how):
    env = gym.make(env_id)
    env.reset(seed=7)
    rollout(env, actions_for(env, 37, seed=1))
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert np.array_equal(twin.unwrapped.state, env.unwrapped.state)
    assert twin.unwrapped.np_random.bit_generator.state == env.unwrapped.np_random.bit_generator.state
    later = actions_for(env, 600, seed=2)
    ours = rollout(env, later)
    # The original has moved on; the copy starts from where the original was.
    assert rollout(twin, later) == ours
    assert env.unwrapped.render_mode == twin.unwrapped.render_mode


@pytest.mark.parametrize("env_id", IDS)
def test_what_pickling_rebuilds_comes_back_as_it_was(env_id):
    # The spaces, parameters and NumPy generator are left out of the pickle and rebuilt from
    # the core, unless the user seeded or replaced them: then they travel as they are.
    env = gym.make(env_id, render_mode="ansi")
    u = env.unwrapped
    twin = pickle.loads(pickle.dumps(env)).unwrapped
    assert twin.observation_space == u.observation_space and twin.action_space == u.action_space
    assert twin.parameters == u.parameters and twin.metadata == u.metadata
    assert twin.spec == u.spec and twin.render_mode == u.render_mode == "ansi"
    # Never seeded: both still seed from entropy, so neither continues the other's generator.
    assert not twin._seeded
    u.action_space.seed(5)
    u.observation_space = gym.spaces.Box(-2.0, 2.0, shape=u.observation_space.shape, dtype=np.float32)
    u.reset(seed=3)
    twin = pickle.loads(pickle.dumps(env)).unwrapped
    assert twin.observation_space == u.observation_space and twin.observation_space.high[0] == 2.0
    assert [twin.action_space.sample() for _ in range(5)] == [u.action_space.sample() for _ in range(5)]
    assert twin.np_random.bit_generator.state == u.np_random.bit_generator.state
    assert twin.np_random_seed == u.np_random_seed == 3
    # reset(seed=None) continues the restored generator, as the original's.
    a, _ = u.reset()
    b, _ = twin.reset()
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_vector_env_copy_goes_on_as_the_original(env_id, how):
    envs = gym.make_vec(env_id, num_envs=5)
    envs.reset(seed=3)
    rng = np.random.default_rng(0)
    if cartpole_rl.TASKS[env_id].continuous:
        draw = lambda: rng.uniform(-1, 1, size=(5, 1)).astype(np.float32)  # noqa: E731
    else:
        draw = lambda: rng.integers(envs.single_action_space.n, size=5)  # noqa: E731
    for _ in range(40):
        envs.step(draw())
    twin = pickle.loads(pickle.dumps(envs)) if how == "pickle" else copy.deepcopy(envs)
    later = [draw() for _ in range(300)]
    results = []
    for e in (envs, twin):
        steps = []
        for a in later:
            obs, rewards, terminated, truncated, _ = e.step(a)
            steps.append((obs.tobytes(), rewards.tobytes(), terminated.tobytes(), truncated.tobytes()))
        results.append(steps)
    assert results[0] == results[1]


def _continue(env, actions):
    return rollout(env, actions)


@pytest.mark.parametrize("env_id", ["cartpole_rl/CartPole-v1", "cartpole_rl/Acrobot-v1"])
def test_an_env_sent_to_a_spawned_process_continues_there_as_here(env_id):
    env = gym.make(env_id)
    env.reset(seed=11)
    rollout(env, actions_for(env, 20))
    later = actions_for(env, 200, seed=5)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        there = pool.apply(_continue, (env, later))
    assert there == rollout(env, later)


def test_a_damaged_pickle_is_refused_with_the_reason():
    env = gym.make("cartpole_rl/CartPole-v1").unwrapped
    restore, (state,) = env._core.__reduce__()
    with pytest.raises(ValueError, match="not a pickled environment"):
        restore(b"{}")
    with pytest.raises(ValueError, match="not a pickled environment"):
        restore(state.replace(b'"masscart":1.0', b'"masscart":0.0'))
    assert restore(state).parameters == env._core.parameters
    envs = gym.make_vec("cartpole_rl/CartPole-v1", num_envs=3)
    restore, (state,) = envs._core.__reduce__()
    with pytest.raises(ValueError, match="not a pickled vector env"):
        restore(b"[1, 2]")
    assert restore(state).num_envs == 3
