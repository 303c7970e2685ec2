"""Reference trajectories of the task family, from the reference packages themselves, for
tests/task_fidelity.rs.

Run from the repository root:

    pip install gymnasium==1.4.0 gymnasium-cartpole-swingup==0.1.8 numpy==2.4.6
    python3 tests/data/make_task_fixtures.py > tests/data/task_fixtures.json

Tasks: Gymnasium's `Acrobot-v1` and `MountainCar-v0`, and `CartPoleSwingUp-v0` of the
`gymnasium-cartpole-swingup` package, stepped with the three actions -1, 0, +1 (as float32 arrays,
the package's continuous action). Each is made with `gymnasium.make`, so the time limit and its
`truncated` flag are the registered ones. Every f64 is written as the 16 hex digits of its
IEEE-754 bits and every f32 observation value as 8, so the test compares bits.

Per task: episodes with uniformly random actions, episodes with a heuristic controller that
reaches the goal (terminating), Acrobot episodes with Gymnasium's `torque_noise_max` (its noise
drawn from the environment's own generator), and reset sequences (`reset(seed=s)` followed by
`reset()` four times) giving the start states, and `random_steps`: 3,000 single steps per task
from states drawn across the whole state space. Acrobot's first observation takes cos and sin of
float32 values, which NumPy computes with its own float32 algorithm: `float32_trig` holds
6,000 such arguments with `np.cos` and `np.sin` of each.
"""

import json
import platform
import sys

import gymnasium as gym
import gymnasium_cartpole_swingup
import numpy as np

TASKS = {
    "acrobot": "Acrobot-v1",
    "mountain-car": "MountainCar-v0",
    "cartpole-swingup": "CartPoleSwingUp-v0",
}


def bits64(value):
    return format(np.float64(value).view(np.uint64), "016x")


def bits32(value):
    return format(np.float32(value).view(np.uint32), "08x")


def state_of(task, env):
    s = env.unwrapped.state
    return [bits64(v) for v in s]


def heuristic(task, env, rng, noise):
    """A controller that reaches the goal (Acrobot, MountainCar) or lasts the whole episode
    without leaving the track (swing-up), with some random actions mixed in."""
    if rng.random() < noise:
        return int(rng.integers(3))
    s = env.unwrapped.state
    if task == "acrobot":
        # Pump energy: torque with the second link's velocity.
        return 2 if s[3] > 0 else 0
    if task == "mountain-car":
        return 2 if s[1] >= 0 else 0
    # Swing-up: keep the cart near the middle, otherwise pump or coast at random.
    x, x_dot, theta, theta_dot = s
    if abs(x_dot) > 1.5 or abs(x) > 1.2:
        return 0 if x + 0.5 * x_dot > 0 else 2
    if rng.random() < 0.5:
        return 1
    return 2 if theta_dot * np.cos(theta) < 0 else 0


def to_env_action(task, action):
    if task == "cartpole-swingup":
        return np.array([float(action) - 1.0], dtype=np.float32)
    return action


def episode(task, seed, policy, torque_noise=0.0, noise=0.1):
    env = gym.make(TASKS[task])
    if torque_noise:
        env.unwrapped.torque_noise_max = torque_noise
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 12345)
    out = {
        "task": task,
        "seed": seed,
        "policy": policy,
        "torque_noise_max": torque_noise,
        "initial_state": state_of(task, env),
        "initial_observation": [bits32(v) for v in obs],
        "actions": [],
        "states": [],
        "observations": [],
        "rewards": [],
        "terminated": [],
        "truncated": [],
    }
    while True:
        if policy == "random":
            action = int(rng.integers(3))
        else:
            action = heuristic(task, env, rng, noise)
        obs, reward, term, trunc, _ = env.step(to_env_action(task, action))
        out["actions"].append(action)
        out["states"].append(state_of(task, env))
        out["observations"].append([bits32(v) for v in obs])
        out["rewards"].append(bits64(reward))
        out["terminated"].append(bool(term))
        out["truncated"].append(bool(trunc))
        if term or trunc:
            break
    env.close()
    return out


def resets(task, seed, count=5):
    env = gym.make(TASKS[task])
    starts = []
    obs, _ = env.reset(seed=seed)
    starts.append({"state": state_of(task, env), "observation": [bits32(v) for v in obs]})
    for _ in range(count - 1):
        obs, _ = env.reset()
        starts.append({"state": state_of(task, env), "observation": [bits32(v) for v in obs]})
    env.close()
    return {"task": task, "seed": seed, "starts": starts}


RANDOM_STATE_RANGES = {
    "acrobot": [(-np.pi, np.pi), (-np.pi, np.pi), (-4 * np.pi, 4 * np.pi), (-9 * np.pi, 9 * np.pi)],
    "mountain-car": [(-1.2, 0.6), (-0.07, 0.07)],
    "cartpole-swingup": [(-2.4, 2.4), (-3.0, 3.0), (-np.pi, np.pi), (-10.0, 10.0)],
}


def random_steps(task, count=3000):
    """Single steps from states drawn across the whole state space, to exercise arithmetic that
    episodes from the start states rarely reach."""
    env = gym.make(TASKS[task])
    env.reset(seed=0)
    rng = np.random.default_rng(99)
    rows = []
    for _ in range(count):
        state = np.array([rng.uniform(lo, hi) for lo, hi in RANDOM_STATE_RANGES[task]])
        action = int(rng.integers(3))
        env.unwrapped.state = state.copy()
        if task == "cartpole-swingup":
            env.unwrapped.t = 0
        _, reward, term, _, _ = env.unwrapped.step(to_env_action(task, action))
        rows.append(
            {
                "state": [bits64(v) for v in state],
                "action": action,
                "next": state_of(task, env),
                "reward": bits64(reward),
                "terminated": bool(term),
            }
        )
    env.close()
    return rows


def main():
    episodes, reset_runs = [], []
    for task in TASKS:
        episodes += [episode(task, s, "random") for s in range(6)]
        episodes += [episode(task, s, "heuristic") for s in range(100, 106)]
        reset_runs += [resets(task, s) for s in (0, 1, 42, 2**32 + 5)]
    episodes += [episode("acrobot", s, "random", torque_noise=0.3) for s in (300, 301)]
    episodes += [episode("acrobot", s, "heuristic", torque_noise=0.3) for s in (302, 303)]
    trig_rng = np.random.default_rng(7)
    xs = np.concatenate(
        [trig_rng.uniform(-0.1, 0.1, 3000), trig_rng.uniform(-8.0, 8.0, 3000)]
    ).astype(np.float32)
    float32_trig = [[bits32(x), bits32(np.cos(x)), bits32(np.sin(x))] for x in xs]
    out = {
        "generator": "tests/data/make_task_fixtures.py",
        "gymnasium": gym.__version__,
        "gymnasium_cartpole_swingup": gymnasium_cartpole_swingup.__version__,
        "numpy": np.__version__,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "episodes": episodes,
        "resets": reset_runs,
        "float32_trig": float32_trig,
        "random_steps": {task: random_steps(task) for task in TASKS},
    }
    json.dump(out, sys.stdout, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
