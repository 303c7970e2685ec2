"""Reference trajectories of the continuous-action classic-control tasks, from Gymnasium
itself, for tests/continuous_fidelity.rs.

Run from the repository root:

    pip install gymnasium==1.4.0 numpy==2.4.6
    python3 tests/data/make_continuous_fixtures.py > tests/data/continuous_fixtures.json

Tasks: Gymnasium's `Pendulum-v1` and `MountainCarContinuous-v0`, each made with
`gymnasium.make` (so the time limit and its `truncated` flag are the registered ones) and
stepped with float32 actions of shape (1,), as their action spaces hold them. Every f64 is
written as the 16 hex digits of its IEEE-754 bits and every f32 as 8, so the test compares bits.

Per task, 50 seeded episodes: uniformly random actions from one and a half times the action
space (so that the reference's clipping is exercised), a heuristic controller with some random
actions mixed in (it swings the pendulum up and holds it; it drives the car to the flag, which
terminates the episode), and the three discrete actions (the bounds and 0); a few episodes with
the parameters `gymnasium.make` takes (Pendulum's `g`, MountainCarContinuous's
`goal_velocity`); reset sequences (`reset(seed=s)` and then `reset()` four times, and
MountainCarContinuous's `reset(options={"low": ..., "high": ...})`); and `random_steps`: 3,000
single steps per task from states drawn across the whole state space (MountainCarContinuous's
as the float32 array a step leaves and as the float64 array a reset leaves).
"""

import json
import platform
import sys

import gymnasium as gym
import numpy as np

TASKS = {
    "pendulum": "Pendulum-v1",
    "mountain-car-continuous": "MountainCarContinuous-v0",
}
HIGH = {"pendulum": 2.0, "mountain-car-continuous": 1.0}


def bits64(value):
    return format(np.float64(value).view(np.uint64), "016x")


def bits32(value):
    return format(np.float32(value).view(np.uint32), "08x")


def state_of(env):
    return [bits64(v) for v in env.unwrapped.state]


def heuristic(task, env, rng):
    high = HIGH[task]
    if rng.random() < 0.1:
        return rng.uniform(-high, high)
    s = env.unwrapped.state
    if task == "mountain-car-continuous":
        return float(np.sign(s[1]) or 1.0) * rng.uniform(0.6, 1.0)
    theta = ((s[0] + np.pi) % (2 * np.pi)) - np.pi
    if abs(theta) < 0.6:
        return float(np.clip(-(12.0 * theta + 2.5 * s[1]), -high, high))
    # Pump energy: torque with the angular velocity, the energy's sign deciding the way.
    energy = 0.5 * s[1] ** 2 + 15.0 * (np.cos(theta) - 1.0)
    return float(np.clip(-np.sign(s[1] * energy) * high, -high, high))


def choose(task, policy, env, rng):
    high = HIGH[task]
    if policy == "random":
        return rng.uniform(-1.5 * high, 1.5 * high)
    if policy == "discrete":
        return [-high, 0.0, high][int(rng.integers(3))]
    return heuristic(task, env, rng)


def episode(task, seed, policy, kwargs=None):
    kwargs = kwargs or {}
    env = gym.make(TASKS[task], **kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 12345)
    out = {
        "task": task,
        "seed": seed,
        "policy": policy,
        "kwargs": kwargs,
        "initial_state": state_of(env),
        "initial_observation": [bits32(v) for v in obs],
        "actions": [],
        "states": [],
        "observations": [],
        "rewards": [],
        "terminated": [],
        "truncated": [],
    }
    while True:
        action = np.array([choose(task, policy, env, rng)], dtype=np.float32)
        obs, reward, term, trunc, _ = env.step(action)
        out["actions"].append(bits32(action[0]))
        out["states"].append(state_of(env))
        out["observations"].append([bits32(v) for v in obs])
        out["rewards"].append(bits64(reward))
        out["terminated"].append(bool(term))
        out["truncated"].append(bool(trunc))
        if term or trunc:
            break
    env.close()
    return out


def resets(task, seed, options=None, count=5):
    env = gym.make(TASKS[task])
    starts = []
    obs, _ = env.reset(seed=seed, options=options)
    starts.append({"state": state_of(env), "observation": [bits32(v) for v in obs]})
    for _ in range(count - 1):
        obs, _ = env.reset(options=options)
        starts.append({"state": state_of(env), "observation": [bits32(v) for v in obs]})
    env.close()
    return {"task": task, "seed": seed, "options": options, "starts": starts}


def random_steps(task, count=3000):
    """Single steps from states drawn across the whole state space."""
    env = gym.make(TASKS[task])
    env.reset(seed=0)
    rng = np.random.default_rng(99)
    rows = []
    high = HIGH[task]
    for k in range(count):
        if task == "pendulum":
            state = np.array([rng.uniform(-3 * np.pi, 3 * np.pi), rng.uniform(-8.0, 8.0)])
            dtype = "float64"
        else:
            state = np.array([rng.uniform(-1.2, 0.6), rng.uniform(-0.07, 0.07)])
            # Near the walls and the flag, where the clipping and the goal test decide.
            if k % 5 == 0:
                state[0] = rng.choice([-1.2, 0.45, 0.6]) + rng.uniform(-0.001, 0.001)
            dtype = "float32" if k % 2 else "float64"
            state = state.astype(dtype)
        action = np.array([rng.uniform(-1.5 * high, 1.5 * high)], dtype=np.float32)
        env.unwrapped.state = state.copy()
        _, reward, term, _, _ = env.unwrapped.step(action)
        rows.append(
            {
                "state": [bits64(v) for v in state],
                "dtype": dtype,
                "action": bits32(action[0]),
                "next": state_of(env),
                "reward": bits64(reward),
                "terminated": bool(term),
            }
        )
    env.close()
    return rows


def main():
    episodes, reset_runs = [], []
    for task in TASKS:
        for seed in range(50):
            policy = ["random", "heuristic", "heuristic", "discrete", "heuristic"][seed % 5]
            episodes.append(episode(task, seed, policy))
        for s in (0, 1, 42, 2**32 + 5):
            reset_runs.append(resets(task, s))
    episodes += [episode("pendulum", s, "heuristic", {"g": 9.81}) for s in (60, 61)]
    episodes += [
        episode("mountain-car-continuous", s, "heuristic", {"goal_velocity": 0.01}) for s in (60, 61)
    ]
    reset_runs.append(resets("mountain-car-continuous", 7, {"low": -0.3, "high": 0.2}))
    out = {
        "generator": "tests/data/make_continuous_fixtures.py",
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "episodes": episodes,
        "resets": reset_runs,
        "random_steps": {task: random_steps(task) for task in TASKS},
    }
    json.dump(out, sys.stdout, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
