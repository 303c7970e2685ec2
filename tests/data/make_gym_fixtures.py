"""Reference trajectories from Gymnasium's own CartPole-v1, for tests/fidelity.rs.

Run from the repository root:

    pip install gymnasium==1.4.0 numpy==2.4.6
    python3 tests/data/make_gym_fixtures.py > tests/data/gym_cartpole_v1.json

The unwrapped environment is used so that balancing episodes are not cut at 500 steps.
Every f64 is written as the 16 hex digits of its IEEE-754 bit pattern, so the test compares
bits, not decimal renderings. Episodes:
  - 10 with uniformly random actions (seeds 0..9),
  - 10 with a noisy linear balancing controller that lasts up to 1000 steps (seeds 100..109),
  - 2 with the controller under the semi-implicit Euler integrator (seeds 200, 201).
"""

import json
import platform
import sys

import gymnasium as gym
import numpy as np

MAX_STEPS = 1000


def bits(value):
    return format(np.float64(value).view(np.uint64), "016x")


def controller(state, rng, noise):
    x, x_dot, theta, theta_dot = state
    if rng.random() < noise:
        return int(rng.integers(2))
    return int(0.05 * x + 0.15 * x_dot + 1.0 * theta + 0.35 * theta_dot > 0.0)


def episode(seed, policy, integrator="euler"):
    env = gym.make("CartPole-v1").unwrapped
    env.kinematics_integrator = integrator
    env.reset(seed=seed)
    rng = np.random.default_rng(seed + 12345)
    initial = [bits(v) for v in env.state]
    actions, states, terminated = [], [], []
    for _ in range(MAX_STEPS):
        if policy == "random":
            action = int(rng.integers(2))
        else:
            action = controller(env.state, rng, 0.1)
        _, _, term, _, _ = env.step(action)
        actions.append(action)
        states.append([bits(v) for v in env.state])
        terminated.append(bool(term))
        if term:
            break
    env.close()
    return {
        "seed": seed,
        "policy": policy,
        "integrator": integrator,
        "initial_state": initial,
        "actions": actions,
        "states": states,
        "terminated": terminated,
    }


def main():
    episodes = [episode(s, "random") for s in range(10)]
    episodes += [episode(s, "controller") for s in range(100, 110)]
    episodes += [episode(s, "controller", "semi-implicit euler") for s in (200, 201)]
    out = {
        "generator": "tests/data/make_gym_fixtures.py",
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "episodes": episodes,
    }
    json.dump(out, sys.stdout, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
