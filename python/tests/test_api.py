"""Gymnasium's API checks, rendering, and bad input raising Python exceptions with reasons."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cartpole_rl
from conftest import IDS


@pytest.mark.parametrize("env_id,reference_id", IDS)
def test_gymnasiums_env_checker_passes(env_id, reference_id):
    check_env(gym.make(env_id).unwrapped)


@pytest.mark.parametrize("env_id,reference_id", IDS)
def test_rgb_and_text_frames_follow_the_state(env_id, reference_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    env.action_space.seed(0)
    for _ in range(5):
        if env.step(env.action_space.sample())[2]:
            break
    assert not np.array_equal(first, env.render())
    text = gym.make(env_id, render_mode="ansi")
    text.reset(seed=0)
    assert isinstance(text.render(), str) and len(text.render().splitlines()) > 3
    # (gymnasium.make itself turns "human" into its HumanRendering of the rgb_array frames.)
    spec = cartpole_rl.TASKS[env_id]
    with pytest.raises(ValueError, match="render_mode 'human' is not supported"):
        cartpole_rl.CartPoleRLEnv(spec.task, render_mode="human", continuous=spec.continuous)


def test_the_tasks_are_the_rust_cores():
    names = {t["name"] for t in cartpole_rl.tasks()}
    assert names == {s.task for s in cartpole_rl.TASKS.values()}


def test_parameters_change_the_physics_and_bad_ones_are_refused():
    heavy = gym.make("cartpole_rl/CartPole-v1", masspole=1.0)
    plain = gym.make("cartpole_rl/CartPole-v1")
    assert heavy.unwrapped.parameters["masspole"] == 1.0
    heavy.reset(seed=0)
    plain.reset(seed=0)
    assert heavy.step(1)[0].tobytes() != plain.step(1)[0].tobytes()
    with pytest.raises(ValueError, match="has no parameter `wind`; its parameters are: force_mag, gravity"):
        gym.make("cartpole_rl/CartPole-v1", wind=3.0)
    with pytest.raises(ValueError, match="masspole"):
        gym.make("cartpole_rl/CartPole-v1", masspole=-1.0)
    with pytest.raises(ValueError, match="must be a number"):
        gym.make("cartpole_rl/CartPole-v1", masspole="heavy")
    with pytest.raises(ValueError, match="cartpole has discrete actions only"):
        cartpole_rl.CartPoleRLEnv("cartpole", continuous=True)
    with pytest.raises(
        ValueError,
        match="unknown task 'lunar-lander'; the tasks are: acrobot, cartpole, cartpole-swingup, mountain-car, mountain-car-continuous, pendulum",
    ):
        cartpole_rl.CartPoleRLEnv("lunar-lander")


def test_wrong_actions_raise_with_the_reason():
    env = gym.make("cartpole_rl/Acrobot-v1").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action 3 does not exist in acrobot; its actions are 0 to 2"):
        env.step(3)
    with pytest.raises(ValueError, match="action -1 does not exist"):
        env.step(-1)
    with pytest.raises(TypeError, match="the action is an int"):
        env.step(1.5)
    with pytest.raises(TypeError, match="the action is an int"):
        env.step("left")
    assert env.step(np.int64(1))[0].shape == (6,)
    swing = gym.make("cartpole_rl/CartPoleSwingUp-v0").unwrapped
    swing.reset(seed=0)
    with pytest.raises(ValueError, match="outside the action space"):
        swing.step(np.array([1.5], dtype=np.float32))
    with pytest.raises(ValueError, match="one finite number"):
        swing.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match="one finite number"):
        swing.step(np.zeros(2, dtype=np.float32))


def test_stepping_out_of_order_raises_reset_needed():
    env = cartpole_rl.CartPoleRLEnv("cartpole")
    with pytest.raises(gym.error.ResetNeeded, match="step called before reset"):
        env.step(0)
    env.reset(seed=0)
    while not env.step(0)[2]:
        pass
    with pytest.raises(gym.error.ResetNeeded, match="already Terminated after .* steps; call reset first"):
        env.step(0)
    env.reset()
    env.step(0)  # a reset makes it usable again
    vec = cartpole_rl.CartPoleRLVectorEnv("cartpole", num_envs=3)
    with pytest.raises(gym.error.ResetNeeded, match="step called before reset"):
        vec.step(np.zeros(3, dtype=np.int64))


def test_bad_seeds_and_options_are_refused():
    env = cartpole_rl.CartPoleRLEnv("cartpole")
    with pytest.raises(ValueError, match="outside 0 to 2\\*\\*64 - 1"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="a seed is an int"):
        env.reset(seed=1.5)
    with pytest.raises(ValueError, match="reset options \\['wind'\\] are not supported by cartpole \\(supported: \\['low', 'high'\\]\\)"):
        env.reset(seed=0, options={"wind": -0.1})
    with pytest.raises(ValueError, match="Lower bound \\(0.2\\) must be lower than higher bound \\(0.1\\)"):
        env.reset(seed=0, options={"low": 0.2, "high": 0.1})
    swing = cartpole_rl.CartPoleRLEnv("cartpole-swingup")
    with pytest.raises(ValueError, match="reset options \\['initial_state'\\] are not supported by cartpole-swingup"):
        swing.reset(seed=0, options={"initial_state": [0, 0, 0, 0]})
    vec = cartpole_rl.CartPoleRLVectorEnv("cartpole", num_envs=3)
    with pytest.raises(ValueError, match="the length must match num_envs=3"):
        vec.reset(seed=[1, 2])
    with pytest.raises(TypeError, match="reset_mask"):
        vec.reset(seed=0, options={"reset_mask": [True, False, True]})


def test_bad_vector_actions_raise_and_leave_the_lanes_as_they_were():
    vec = cartpole_rl.CartPoleRLVectorEnv("cartpole", num_envs=3)
    vec.reset(seed=0)
    before = [vec.state(i).copy() for i in range(3)]
    with pytest.raises(ValueError, match="lane 2: action 5 does not exist in cartpole"):
        vec.step(np.array([0, 1, 5]))
    with pytest.raises(ValueError, match="actions must have shape \\(3,\\)"):
        vec.step(np.array([0, 1]))
    assert all(np.array_equal(b, vec.state(i)) for i, b in enumerate(before))
    with pytest.raises(ValueError, match="lane 3 does not exist"):
        vec.state(3)
    with pytest.raises(ValueError, match="num_envs must be"):
        cartpole_rl.CartPoleRLVectorEnv("cartpole", num_envs=0)


@pytest.mark.parametrize("task", ["cartpole", "acrobot"])
def test_the_vector_envs_results_do_not_depend_on_its_threads(task):
    n = 4102  # above 2 x 2,048 lanes, two threads step two parts (of 2,051: a tail of three)
    one = cartpole_rl.CartPoleRLVectorEnv(task, num_envs=n, threads=1)
    two = cartpole_rl.CartPoleRLVectorEnv(task, num_envs=n, threads=2)
    assert (one._core.parts, two._core.parts) == (1, 2)
    a, b = one.reset(seed=5), two.reset(seed=5)
    assert a[0].tobytes() == b[0].tobytes()
    rng = np.random.default_rng(0)
    for _ in range(60):
        actions = rng.integers(one.single_action_space.n, size=n)
        for x, y in zip(one.step(actions)[:4], two.step(actions)[:4]):
            assert x.tobytes() == y.tobytes()


def test_a_vector_env_without_copy_refills_the_same_arrays():
    vec = gym.make_vec("cartpole_rl/CartPole-v1", num_envs=5, copy=False)
    vec.reset(seed=0)
    a = vec.step(np.zeros(5, dtype=np.int64))
    b = vec.step(np.zeros(5, dtype=np.int64))
    assert all(x is y for x, y in zip(a[:4], b[:4]))
    copying = gym.make_vec("cartpole_rl/CartPole-v1", num_envs=5)
    copying.reset(seed=0)
    a = copying.step(np.zeros(5, dtype=np.int64))
    b = copying.step(np.zeros(5, dtype=np.int64))
    assert not np.shares_memory(a[0], b[0])


def test_the_extension_is_built_for_the_stable_abi():
    # One wheel (cp39-abi3) installs on every CPython from 3.9 on.
    assert cartpole_rl._core.__file__.endswith(".abi3.so"), cartpole_rl._core.__file__
