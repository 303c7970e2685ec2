"""Stable-Baselines3's DQN on the reference environments, measured the way `cartpole train-dqn
--seeds` measures ours: every EVAL_INTERVAL environment steps a greedy evaluation over 100
episodes on seeds apart from training (episode i starts as reset(seed=1_000_000_000 + i)); a
seed is solved at the first evaluation whose mean return reaches the task's threshold, and
training stops there. Prints one row per seed and the share solved with the median environment
steps and wall seconds over the solved seeds.

Hyper-parameters: the RL Zoo's tuned DQNs (hyperparams/dqn.yml) for Acrobot-v1 and
MountainCar-v0; for the swing-up, which the Zoo does not cover, the Acrobot settings with the
same three actions (-1, 0, +1 times force_mag, through a discrete-to-continuous wrapper) and the
same budget as ours, judged by its best evaluation (the package defines no threshold) and by
the best evaluation's model played again on 100 fresh episodes (seeds 2,000,000,000 + i).

    pip install stable-baselines3==2.9.2 gymnasium==1.4.0 gymnasium-cartpole-swingup==0.1.8
    # (measured with torch 2.15.0, which that pulls from PyPI, on the CPU)
    python3 scripts/sb3_dqn.py --env acrobot --seeds 0..3
    # SB3 beside ours in `cartpole benchmark`: every task on the benchmark's seeds, into one
    # scores file (runs already in it are kept), then `cartpole benchmark --scores sb3.json`
    for t in cartpole acrobot mountain-car cartpole-swingup; do
        python3 scripts/sb3_dqn.py --env $t --seeds 20000..20020 --benchmark-scores sb3.json
    done
"""

import argparse
import copy
import json
import os
import statistics
import sys
import time

import gymnasium as gym
import gymnasium_cartpole_swingup  # noqa: F401  (registers CartPoleSwingUp-v0)
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback

EVAL_SEED = 1_000_000_000
# Fresh episodes for the best model at the end (the best evaluation is a maximum over noisy
# evaluations, so it overstates the model it picks; these seeds were not used to pick it).
FRESH_SEED = 2_000_000_000

# The RL Zoo's tuned Acrobot-v1 DQN, also used for the swing-up.
ACROBOT_HP = dict(
    learning_rate=6.3e-4,
    batch_size=128,
    buffer_size=50_000,
    learning_starts=0,
    gamma=0.99,
    target_update_interval=250,
    train_freq=4,
    gradient_steps=-1,
    exploration_fraction=0.12,
    exploration_final_eps=0.1,
    policy_kwargs=dict(net_arch=[256, 256]),
)

ZOO = {
    "cartpole": dict(
        gym_id="CartPole-v1",
        threshold=475.0,
        total=50_000,
        eval_interval=500,
        hp=dict(
            learning_rate=2.3e-3,
            batch_size=64,
            buffer_size=100_000,
            learning_starts=1_000,
            gamma=0.99,
            target_update_interval=10,
            train_freq=256,
            gradient_steps=128,
            exploration_fraction=0.16,
            exploration_final_eps=0.04,
            policy_kwargs=dict(net_arch=[256, 256]),
        ),
    ),
    "acrobot": dict(
        gym_id="Acrobot-v1",
        threshold=-100.0,
        total=100_000,
        eval_interval=2_000,
        hp=ACROBOT_HP,
    ),
    "mountain-car": dict(
        gym_id="MountainCar-v0",
        threshold=-110.0,
        total=120_000,
        eval_interval=2_000,
        hp=dict(
            learning_rate=4e-3,
            batch_size=128,
            buffer_size=10_000,
            learning_starts=1_000,
            gamma=0.98,
            target_update_interval=600,
            train_freq=16,
            gradient_steps=8,
            exploration_fraction=0.2,
            exploration_final_eps=0.07,
            policy_kwargs=dict(net_arch=[256, 256]),
        ),
    ),
    "cartpole-swingup": dict(
        gym_id="CartPoleSwingUp-v0",
        threshold=None,
        total=100_000,
        eval_interval=5_000,
        hp=ACROBOT_HP,
    ),
}


class ThreeForces(gym.ActionWrapper):
    """The swing-up's continuous action in [-1, 1] as the three actions -1, 0, +1."""

    def __init__(self, env):
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(3)

    def action(self, action):
        return np.array([float(action) - 1.0], dtype=np.float32)


def make(task):
    env = gym.make(ZOO[task]["gym_id"])
    return ThreeForces(env) if task == "cartpole-swingup" else env


def greedy_mean(model, task, episodes=100, first_seed=EVAL_SEED):
    envs = [make(task) for _ in range(episodes)]
    obs = np.stack([e.reset(seed=first_seed + i)[0] for i, e in enumerate(envs)])
    returns = np.zeros(episodes)
    running = np.ones(episodes, dtype=bool)
    while running.any():
        actions, _ = model.predict(obs, deterministic=True)
        for i, env in enumerate(envs):
            if not running[i]:
                continue
            o, r, term, trunc, _ = env.step(int(actions[i]))
            obs[i] = o
            returns[i] += r
            if term or trunc:
                running[i] = False
    return float(returns.mean())


class Evaluate(BaseCallback):
    def __init__(self, task, start):
        super().__init__()
        self.task, self.start = task, start
        self.spec = ZOO[task]
        self.solved_at = None
        self.best = -np.inf
        self.best_policy = None
        self.evals = []

    def _on_step(self):
        if self.num_timesteps % self.spec["eval_interval"] != 0:
            return True
        mean = greedy_mean(self.model, self.task)
        if mean > self.best:
            self.best = mean
            self.best_policy = copy.deepcopy(self.model.policy.state_dict())
        self.evals.append((self.num_timesteps, mean))
        threshold = self.spec["threshold"]
        if threshold is not None and mean >= threshold:
            self.solved_at = (self.num_timesteps, time.perf_counter() - self.start)
            return False
        return True


def add_score(path, task, seed, cb):
    """Adds one run to a `cartpole-rl/benchmark-scores` file: its score as ours is taken (the best
    evaluation's mean over the 100 episodes from EVAL_SEED), its steps and its evaluations."""
    try:
        with open(path) as f:
            scores = json.load(f)
    except FileNotFoundError:
        scores = dict(format="cartpole-rl/benchmark-scores", format_version=1,
                      learner="Stable-Baselines3 DQN", runs=[])
    steps = cb.solved_at[0] if cb.solved_at else ZOO[task]["total"]
    run = dict(
        task=task,
        seed=seed,
        solved=cb.solved_at is not None,
        score=cb.best if cb.evals else None,
        env_steps_to_solve=cb.solved_at[0] if cb.solved_at else None,
        env_steps=steps,
        evaluations=[[s, m] for s, m in cb.evals],
    )
    scores["runs"] = [r for r in scores["runs"] if (r["task"], r["seed"]) != (task, seed)] + [run]
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(scores, f, indent=1)
    os.replace(tmp, path)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", choices=sorted(ZOO), required=True)
    parser.add_argument("--seeds", default="0..3")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--benchmark-scores", metavar="FILE",
                        help="add each run to this scores file for `cartpole benchmark --scores`")
    args = parser.parse_args()
    torch.set_num_threads(1)
    a, b = (int(x) for x in args.seeds.split(".."))
    spec = ZOO[args.env]
    rows = []
    for seed in range(a, b):
        env = make(args.env)
        env.reset(seed=seed)
        model = DQN("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **spec["hp"])
        start = time.perf_counter()
        cb = Evaluate(args.env, start)
        model.learn(total_timesteps=spec["total"], callback=cb)
        wall = time.perf_counter() - start
        best_fresh = None
        if cb.best_policy is not None:
            model.policy.load_state_dict(cb.best_policy)
            best_fresh = greedy_mean(model, args.env, first_seed=FRESH_SEED)
        row = dict(
            seed=seed,
            solved=cb.solved_at is not None,
            env_steps=cb.solved_at[0] if cb.solved_at else None,
            wall_seconds=cb.solved_at[1] if cb.solved_at else wall,
            best_mean=cb.best,
            final_mean=cb.evals[-1][1] if cb.evals else None,
            best_model_fresh_mean=best_fresh,
        )
        rows.append(row)
        if args.benchmark_scores:
            add_score(args.benchmark_scores, args.env, seed, cb)
        print(json.dumps(row), file=sys.stderr, flush=True)
    solved = [r for r in rows if r["solved"]]
    summary = dict(
        env=args.env,
        seeds=args.seeds,
        solved=len(solved),
        runs=len(rows),
        median_env_steps=statistics.median([r["env_steps"] for r in solved]) if solved else None,
        median_wall_seconds=statistics.median([r["wall_seconds"] for r in solved]) if solved else None,
        median_best_mean=statistics.median([r["best_mean"] for r in rows]),
        median_best_model_fresh_mean=statistics.median([r["best_model_fresh_mean"] for r in rows]),
        rows=rows,
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{args.env}: SB3 DQN solved {summary['solved']}/{summary['runs']} seeds; "
            f"median env steps {summary['median_env_steps']}, median wall s "
            f"{summary['median_wall_seconds']}, median best evaluation {summary['median_best_mean']:.1f}"
        )


if __name__ == "__main__":
    main()
