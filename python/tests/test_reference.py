"""Trajectories of every task, single and vector, bit for bit against the references."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import cartpole_rl
from conftest import IDS, DiscreteTwin, is_twin, make_reference


def state_of(env) -> np.ndarray:
    return np.asarray(env.unwrapped.state, dtype=np.float64)


def heuristic(env_id: str, obs: np.ndarray, rng: np.random.Generator):
    """Actions that make long episodes: balance CartPole, swing MountainCar and Acrobot."""
    spec = cartpole_rl.TASKS[env_id]
    if spec.task == "cartpole":
        return int(obs[2] + 0.5 * obs[3] > 0)
    if spec.task == "mountain-car":
        return 2 if obs[1] >= 0 else 0
    if spec.task == "acrobot":
        return 2 if obs[4] + obs[5] >= 0 else 0
    if spec.task == "mountain-car-continuous":
        u = 1.0 if obs[1] >= 0 else -1.0
        high = 1.0
    elif spec.task == "pendulum":
        # Pump energy with the angular velocity; hold it near upright.
        cos, sin, speed = (float(v) for v in obs)
        theta = np.arctan2(sin, cos)
        energy = 0.5 * speed**2 + 15.0 * (cos - 1.0)
        u = -(12.0 * theta + 2.5 * speed) if cos > 0.8 else -np.sign(speed * energy) * 2.0
        u, high = float(np.clip(u, -2.0, 2.0)), 2.0
    else:
        # The swing-up: pump energy, and keep the cart near the middle.
        u = float(np.clip(np.sign(obs[3] * np.cos(obs[2])) - obs[0] - obs[1], -1.0, 1.0))
        high = 1.0
    if spec.continuous:
        return np.array([u if rng.random() < 0.9 else rng.uniform(-high, high)], dtype=np.float32)
    return int(np.sign(u) + 1) if rng.random() < 0.9 else 1


def random_action(env_id: str, env, rng: np.random.Generator):
    if cartpole_rl.TASKS[env_id].continuous:
        space = env.action_space
        return rng.uniform(space.low, space.high).astype(np.float32)
    return int(rng.integers(env.action_space.n))


def assert_same_step(ours, ref, t):
    (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = ours, ref
    assert o1.dtype == o2.dtype and o1.shape == o2.shape, t
    assert o1.tobytes() == o2.tobytes(), (t, o1, o2)
    assert type(r1) is type(r2) and np.float64(r1).tobytes() == np.float64(r2).tobytes(), (t, r1, r2)
    assert (te1, tr1) == (te2, tr2), (t, te1, tr1, te2, tr2)
    assert i1 == i2 == {}


def run_both(env_id, policy, seed, episodes, kwargs=None, max_steps=None):
    kwargs = kwargs or {}
    limit = {} if max_steps is None else {"max_episode_steps": max_steps}
    ours = gym.make(env_id, **kwargs, **limit)
    ref = make_reference(env_id, **limit)
    if "torque_noise_max" in kwargs:
        ref.unwrapped.torque_noise_max = kwargs["torque_noise_max"]
    rng = np.random.default_rng(seed)
    steps = 0
    ends = set()
    for episode in range(episodes):
        # The first reset is seeded; the later ones draw from the environment's generator.
        s = seed if episode == 0 else None
        (o1, i1), (o2, i2) = ours.reset(seed=s), ref.reset(seed=s)
        assert o1.tobytes() == o2.tobytes() and i1 == i2 == {}
        assert state_of(ours).tobytes() == state_of(ref).tobytes()
        assert ours.unwrapped.np_random.bit_generator.state == ref.unwrapped.np_random.bit_generator.state
        obs = o1
        while True:
            action = policy(env_id, ours, obs, rng)
            a, b = ours.step(action), ref.step(action)
            assert_same_step(a, b, (episode, steps))
            assert state_of(ours).tobytes() == state_of(ref).tobytes(), (episode, steps)
            obs, steps = a[0], steps + 1
            if a[2] or a[3]:
                ends.add("terminated" if a[2] else "truncated")
                break
    assert ours.unwrapped.np_random.bit_generator.state == ref.unwrapped.np_random.bit_generator.state
    return steps, ends


@pytest.mark.parametrize("env_id,reference_id", IDS)
def test_spaces_equal_the_references(env_id, reference_id):
    ours, ref = gym.make(env_id), make_reference(env_id)
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    assert ours.spec.max_episode_steps == ref.spec.max_episode_steps
    assert ours.spec.reward_threshold == ref.spec.reward_threshold


@pytest.mark.parametrize("env_id,reference_id", IDS)
@pytest.mark.parametrize("seed", [0, 7, 12345])
def test_random_actions_match_the_reference(env_id, reference_id, seed):
    steps, _ = run_both(env_id, lambda e, env, o, rng: random_action(e, env, rng), seed, 12)
    assert steps > 100


@pytest.mark.parametrize("env_id,reference_id", IDS)
def test_long_episodes_match_the_reference(env_id, reference_id):
    spec = cartpole_rl.TASKS[env_id]
    steps, ends = run_both(env_id, lambda e, env, o, rng: heuristic(e, o, rng), 3, 3)
    # The heuristics last: CartPole and the swing-up balance to their limit in all three
    # episodes (and nothing ends a pendulum's early); Acrobot and both mountain cars reach
    # their goal in all three.
    if spec.task in ("cartpole", "cartpole-swingup", "pendulum"):
        assert ends == {"truncated"} and steps == 3 * spec.max_episode_steps, (steps, ends)
    else:
        assert ends == {"terminated"} and steps >= 3 * 100, (steps, ends)


@pytest.mark.parametrize(
    "env_id",
    ["cartpole_rl/CartPole-v1", "cartpole_rl/Acrobot-v1", "cartpole_rl/MountainCar-v0", "cartpole_rl/MountainCarContinuousDiscrete-v0"],
)
def test_reset_bounds_draw_the_start_as_the_reference(env_id):
    ours, ref = gym.make(env_id), make_reference(env_id)
    for seed, options in [(3, {"low": -0.2, "high": 0.3}), (None, {"high": 0.01}), (None, {"low": -0.7}), (4, {}), (None, None)]:
        a, b = ours.reset(seed=seed, options=options), ref.reset(seed=seed, options=options)
        assert a[0].tobytes() == b[0].tobytes(), (seed, options)
        assert state_of(ours).tobytes() == state_of(ref).tobytes()
        assert ours.unwrapped.np_random.bit_generator.state == ref.unwrapped.np_random.bit_generator.state
        for _ in range(5):
            a, b = ours.step(1), ref.step(1)
            assert_same_step(a, b, (seed, options))
            if a[2] or a[3]:
                break
    vec = gym.make_vec(env_id, num_envs=3)
    rvec = reference_vector(env_id, 3)
    options = {"low": -0.15, "high": -0.05}
    assert vec.reset(seed=8, options=options)[0].tobytes() == rvec.reset(seed=8, options=options)[0].tobytes()
    assert vec.reset(options=options)[0].tobytes() == rvec.reset(options=options)[0].tobytes()


def test_pendulums_reset_options_draw_the_start_as_the_reference():
    ours, ref = gym.make("cartpole_rl/Pendulum-v1"), gym.make("Pendulum-v1")
    for seed, options in [(3, {"x_init": 0.5, "y_init": 0.1}), (None, {"x_init": 2}), (None, {"y_init": 0.0}), (4, None)]:
        a, b = ours.reset(seed=seed, options=options), ref.reset(seed=seed, options=options)
        assert a[0].tobytes() == b[0].tobytes(), (seed, options)
        assert state_of(ours).tobytes() == state_of(ref).tobytes()
        for _ in range(5):
            action = np.array([0.7], dtype=np.float32)
            assert_same_step(ours.step(action), ref.step(action), (seed, options))
    with pytest.raises(ValueError, match=r"reset options \['low'\] are not supported by pendulum"):
        ours.reset(options={"low": 0.1})
    vec = gym.make_vec("cartpole_rl/Pendulum-v1", num_envs=3)
    rvec = gym.make_vec("Pendulum-v1", num_envs=3, vectorization_mode="sync")
    options = {"x_init": 0.2, "y_init": 0.3}
    assert vec.reset(seed=8, options=options)[0].tobytes() == rvec.reset(seed=8, options=options)[0].tobytes()


def test_short_time_limits_truncate_as_the_reference():
    steps, ends = run_both("cartpole_rl/CartPole-v1", lambda e, env, o, rng: heuristic(e, o, rng), 1, 4, max_steps=17)
    assert ends == {"truncated"} and steps == 4 * 17


def test_acrobot_torque_noise_draws_from_the_same_generator():
    run_both(
        "cartpole_rl/Acrobot-v1",
        lambda e, env, o, rng: random_action(e, env, rng),
        5,
        3,
        kwargs={"torque_noise_max": 0.5},
    )


def test_a_generator_set_from_outside_is_the_one_the_task_draws_from():
    ours, ref = gym.make("cartpole_rl/CartPole-v1"), gym.make("CartPole-v1")
    ours.reset(seed=1)
    ref.reset(seed=1)
    ours.unwrapped.np_random = np.random.default_rng(99)
    ref.unwrapped.np_random = np.random.default_rng(99)
    assert ours.reset()[0].tobytes() == ref.reset()[0].tobytes()


def assert_same_vector_step(a, b, ours, ref, t):
    """One vector step's results and every lane's exact state, ours against the reference's."""
    for k, name in enumerate(["observations", "rewards", "terminated", "truncated"]):
        assert a[k].dtype == b[k].dtype, (t, name)
        assert a[k].tobytes() == b[k].tobytes(), (t, name, a[k], b[k])
    for i in range(ours.num_envs):
        assert ours.state(i).tobytes() == np.asarray(ref.envs[i].unwrapped.state, dtype=np.float64).tobytes()


def reference_vector(env_id: str, n: int):
    spec = cartpole_rl.TASKS[env_id]
    if is_twin(env_id):
        return gym.vector.SyncVectorEnv([lambda: DiscreteTwin(gym.make(spec.reference_id)) for _ in range(n)])
    return gym.make_vec(spec.reference_id, num_envs=n, vectorization_mode="sync")


VECTOR_IDS = [(i, r) for i, r in IDS if not cartpole_rl.TASKS[i].continuous]


@pytest.mark.parametrize("env_id,reference_id", VECTOR_IDS)
@pytest.mark.parametrize("copy", [True, False])
def test_the_vector_env_matches_the_reference_sync_vector_env(env_id, reference_id, copy):
    n = 11  # CartPole steps lanes four at a time: two groups, then three lanes on their own
    ours = gym.make_vec(env_id, num_envs=n, copy=copy)
    assert isinstance(ours, cartpole_rl.CartPoleRLVectorEnv)
    ref = reference_vector(env_id, n)
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.single_action_space == ref.single_action_space
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    rng = np.random.default_rng(4)
    o1, _ = ours.reset(seed=11)
    o2, _ = ref.reset(seed=11)
    assert o1.tobytes() == o2.tobytes()
    autoresets = 0
    limit = cartpole_rl.TASKS[env_id].max_episode_steps
    for t in range(limit + 300):
        # Half the lanes balance or swing (long episodes), half act at random.
        actions = np.array(
            [heuristic(env_id, o1[i], rng) if i % 2 else int(rng.integers(ours.single_action_space.n)) for i in range(n)],
            dtype=np.int64,
        )
        a, b = ours.step(actions), ref.step(actions)
        assert_same_vector_step(a, b, ours, ref, t)
        autoresets += int(np.sum(a[2] | a[3]))
        o1 = a[0].copy()
    assert autoresets > n


def test_a_masked_reset_resets_only_its_lanes_as_the_reference_does():
    n = 4
    ours = gym.make_vec("cartpole_rl/CartPole-v1", num_envs=n)
    ref = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync")
    ours.reset(seed=2)
    ref.reset(seed=2)
    for _ in range(5):
        a, b = ours.step(np.ones(n, dtype=np.int64)), ref.step(np.ones(n, dtype=np.int64))
    mask = np.array([True, False, True, False])
    a, _ = ours.reset(seed=[50, None, 51, None], options={"reset_mask": mask})
    b, _ = ref.reset(seed=[50, None, 51, None], options={"reset_mask": mask})
    assert a.tobytes() == b.tobytes()
    for _ in range(30):
        a, b = ours.step(np.zeros(n, dtype=np.int64)), ref.step(np.zeros(n, dtype=np.int64))
        for x, y in zip(a[:4], b[:4]):
            assert x.tobytes() == y.tobytes()


CONTINUOUS_IDS = [i for i, _ in IDS if cartpole_rl.TASKS[i].continuous]


@pytest.mark.parametrize("env_id", CONTINUOUS_IDS)
@pytest.mark.parametrize("copy", [True, False])
def test_the_continuous_vector_env_matches_the_reference_sync_vector_env(env_id, copy):
    n = 7
    spec = cartpole_rl.TASKS[env_id]
    assert spec.continuous
    ours = gym.make_vec(env_id, num_envs=n, copy=copy)
    assert isinstance(ours, cartpole_rl.CartPoleRLVectorEnv)
    ref = gym.make_vec(spec.reference_id, num_envs=n, vectorization_mode="sync")
    assert ours.single_action_space == ref.single_action_space
    assert ours.action_space == ref.action_space
    assert ours.single_observation_space == ref.single_observation_space
    rng = np.random.default_rng(9)
    o1, _ = ours.reset(seed=21)
    o2, _ = ref.reset(seed=21)
    assert o1.tobytes() == o2.tobytes()
    ends = 0
    for t in range(spec.max_episode_steps + 200):
        space = ours.single_action_space
        actions = np.stack(
            [heuristic(env_id, o1[i], rng) if i % 2 else rng.uniform(space.low, space.high).astype(np.float32) for i in range(n)]
        )
        assert actions.shape == (n, 1) and actions.dtype == np.float32
        a, b = ours.step(actions), ref.step(actions)
        assert_same_vector_step(a, b, ours, ref, t)
        ends += int(np.sum(a[2] | a[3]))
        o1 = a[0].copy()
    assert ends >= n


def test_the_continuous_vector_env_refuses_actions_it_cannot_take():
    envs = gym.make_vec("cartpole_rl/CartPoleSwingUp-v0", num_envs=3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"lane 1: action 1.5 is outside the action space \[-1, 1\]"):
        envs.step(np.array([[0.0], [1.5], [0.0]], dtype=np.float32))
    with pytest.raises(ValueError, match="lane 2"):
        envs.step(np.array([[0.0], [0.0], [np.nan]], dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \(3, 1\)"):
        envs.step(np.zeros((2, 1), dtype=np.float32))
    # Refused steps change nothing: the next good step is the first one.
    twin = gym.make_vec("cartpole_rl/CartPoleSwingUp-v0", num_envs=3)
    twin.reset(seed=0)
    good = np.full((3, 1), 0.5, dtype=np.float32)
    assert envs.step(good)[0].tobytes() == twin.step(good)[0].tobytes()
