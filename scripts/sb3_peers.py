"""Stable-Baselines3's DQN, PPO, A2C, SAC and TD3 on the reference environments, measured the way
`cartpole train-dqn --seeds` and `cartpole train-pg --seeds` measure ours: every EVAL_INTERVAL
environment steps a greedy evaluation over 100 episodes on seeds apart from training (episode i
starts as reset(seed=1_000_000_000 + i)), its 100 episodes stepped as one vector env (for
CartPole, Gymnasium's own numpy-vectorised CartPole, each episode started from its seeded
state), so that SB3's wall time is its training, not a Python loop over episodes; a seed is
solved at the first evaluation whose mean return reaches the task's threshold, and training
stops there (with --full-budget it trains on to its budget and the final model is scored too).
Prints one row per seed and the share solved with the median environment steps and wall
seconds over the solved seeds.

Hyper-parameters: the RL Zoo's (hyperparams/dqn.yml, ppo.yml, a2c.yml, sac.yml, td3.yml) for
each algorithm and task the Zoo covers, with its VecNormalize where it says `normalize: true`
(the evaluation reads observations through the training statistics, frozen). Where the Zoo has
none, said in NOTES: for the swing-up, the DQN takes the Zoo's Acrobot settings and PPO the
project's own configs/ppo-cartpole-swingup.toml, with the same three actions (-1, 0, +1 times
force_mag, through a discrete-to-continuous wrapper), and SAC configs/sac-cartpole-swingup.toml's
on the continuous force, judged by its best evaluation (the package defines no threshold) and
by the best evaluation's model played again on 100 fresh episodes (seeds 2,000,000,000 + i).
SAC and TD3 train on the continuous action (Pendulum's torque, the swing-up's force). Budgets
are the Zoo's, cut to our configs' where the Zoo's is larger (said in NOTES).

    pip install stable-baselines3==2.9.2 gymnasium==1.4.0 gymnasium-cartpole-swingup==0.1.8
    # (torch comes with it from PyPI and runs on the CPU; the output names the versions)
    python3 scripts/sb3_peers.py --algo ppo --env cartpole --seeds 0..3
    python3 scripts/sb3_peers.py --algo sac --env pendulum --seeds 1000..1010 --full-budget
    # SB3 beside ours in `cartpole benchmark`: every task on the benchmark's seeds, into one
    # scores file per algorithm (runs already in it are kept), then
    # `cartpole benchmark --scores sb3-dqn.json`
    for t in cartpole acrobot mountain-car cartpole-swingup; do
        python3 scripts/sb3_peers.py --algo dqn --env $t --seeds 20000..20020 --benchmark-scores sb3-dqn.json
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
from stable_baselines3 import A2C, DQN, PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

EVAL_SEED = 1_000_000_000
# Fresh episodes for the best model at the end (the best evaluation is a maximum over noisy
# evaluations, so it overstates the model it picks; these seeds were not used to pick it).
FRESH_SEED = 2_000_000_000

TASKS = {
    "cartpole": dict(gym_id="CartPole-v1", threshold=475.0),
    "acrobot": dict(gym_id="Acrobot-v1", threshold=-100.0),
    "mountain-car": dict(gym_id="MountainCar-v0", threshold=-110.0),
    "cartpole-swingup": dict(gym_id="CartPoleSwingUp-v0", threshold=None),
    # Pendulum-v1 defines no threshold: -200, the level the RL Zoo reports for its SAC, as ours.
    "pendulum": dict(gym_id="Pendulum-v1", threshold=-200.0),
}

# The learners of a continuous action: the swing-up's force stays continuous for them.
CONTINUOUS = {"sac", "td3"}


def lin(start):
    """The Zoo's `lin_<start>`: linear from `start` to 0 over training."""
    return lambda progress_remaining: progress_remaining * start


# The RL Zoo's tuned Acrobot-v1 DQN, also used for the swing-up.
ACROBOT_DQN = dict(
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

# (algorithm, task) -> budget, evaluation interval (ours for the same task), lanes,
# VecNormalize, hyper-parameters.
ZOO = {
    ("dqn", "cartpole"): dict(
        total=50_000, eval_interval=500, n_envs=1, normalize=False,
        hp=dict(
            learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1_000,
            gamma=0.99, target_update_interval=10, train_freq=256, gradient_steps=128,
            exploration_fraction=0.16, exploration_final_eps=0.04,
            policy_kwargs=dict(net_arch=[256, 256]),
        ),
    ),
    ("dqn", "acrobot"): dict(
        total=100_000, eval_interval=2_000, n_envs=1, normalize=False, hp=ACROBOT_DQN),
    ("dqn", "mountain-car"): dict(
        total=120_000, eval_interval=2_000, n_envs=1, normalize=False,
        hp=dict(
            learning_rate=4e-3, batch_size=128, buffer_size=10_000, learning_starts=1_000,
            gamma=0.98, target_update_interval=600, train_freq=16, gradient_steps=8,
            exploration_fraction=0.2, exploration_final_eps=0.07,
            policy_kwargs=dict(net_arch=[256, 256]),
        ),
    ),
    ("dqn", "cartpole-swingup"): dict(
        total=100_000, eval_interval=5_000, n_envs=1, normalize=False, hp=ACROBOT_DQN),
    ("ppo", "cartpole"): dict(
        total=100_000, eval_interval=2_560, n_envs=8, normalize=False,
        hp=dict(
            n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20, ent_coef=0.0,
            learning_rate=lin(1e-3), clip_range=lin(0.2),
        ),
    ),
    ("ppo", "acrobot"): dict(
        total=500_000, eval_interval=16_384, n_envs=16, normalize=True,
        hp=dict(n_steps=256, gae_lambda=0.94, gamma=0.99, n_epochs=4, ent_coef=0.0),
    ),
    ("ppo", "mountain-car"): dict(
        total=1_000_000, eval_interval=16_384, n_envs=16, normalize=True,
        hp=dict(n_steps=16, gae_lambda=0.98, gamma=0.99, n_epochs=4, ent_coef=0.0),
    ),
    ("ppo", "cartpole-swingup"): dict(
        total=500_000, eval_interval=49_152, n_envs=8, normalize=True, norm_reward=False,
        hp=dict(
            n_steps=256, batch_size=256, gae_lambda=0.95, gamma=0.995, n_epochs=10,
            ent_coef=0.01, learning_rate=lin(2e-3), clip_range=0.2,
        ),
    ),
    ("a2c", "cartpole"): dict(
        total=500_000, eval_interval=2_560, n_envs=8, normalize=False, hp=dict(ent_coef=0.0)),
    # configs/sac-pendulum.toml and td3-pendulum.toml are these.
    ("sac", "pendulum"): dict(
        total=20_000, eval_interval=2_000, n_envs=1, normalize=False,
        hp=dict(learning_rate=1e-3),
    ),
    ("td3", "pendulum"): dict(
        total=20_000, eval_interval=2_000, n_envs=1, normalize=False,
        hp=dict(
            gamma=0.98, buffer_size=200_000, learning_starts=10_000, learning_rate=1e-3,
            action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
            policy_kwargs=dict(net_arch=[400, 300]),
        ),
    ),
    ("sac", "cartpole-swingup"): dict(
        total=80_000, eval_interval=5_000, n_envs=1, normalize=False,
        hp=dict(
            learning_rate=lin(1e-3), buffer_size=100_000, learning_starts=1_000,
            policy_kwargs=dict(net_arch=[128, 128]),
        ),
    ),
}

NOTES = {
    ("dqn", "cartpole-swingup"): "the Zoo has no swing-up: its Acrobot-v1 DQN, at our budget",
    ("ppo", "acrobot"): "the Zoo's budget of 1,000,000 steps cut to our config's 500,000",
    ("ppo", "cartpole-swingup"):
        "the Zoo has no swing-up: configs/ppo-cartpole-swingup.toml's settings, observations "
        "normalised as ours are (no reward normalisation)",
    ("sac", "cartpole-swingup"):
        "the Zoo has no swing-up: configs/sac-cartpole-swingup.toml's settings",
}

ALGOS = {"dqn": DQN, "ppo": PPO, "a2c": A2C, "sac": SAC, "td3": TD3}
LEARNER = {algo: f"Stable-Baselines3 {algo.upper()}" for algo in ALGOS}


class ThreeForces(gym.ActionWrapper):
    """The swing-up's continuous action in [-1, 1] as the three actions -1, 0, +1."""

    def __init__(self, env):
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(3)

    def action(self, action):
        return np.array([float(action) - 1.0], dtype=np.float32)


def make(task, continuous=False):
    """The task's environment; the swing-up with its three forces unless `continuous`."""
    env = gym.make(TASKS[task]["gym_id"])
    return ThreeForces(env) if task == "cartpole-swingup" and not continuous else env


def evaluation_env(task, episodes, first_seed, continuous=False):
    """`episodes` episodes as one vector env, episode i started as reset(seed=first_seed + i):
    its first observations."""
    if task == "cartpole":
        venv = gym.make_vec("CartPole-v1", num_envs=episodes, vectorization_mode="vector_entry_point")
        venv.reset(seed=0)
        states = []
        for i in range(episodes):
            single = gym.make("CartPole-v1")
            single.reset(seed=first_seed + i)
            states.append(np.array(single.unwrapped.state, dtype=np.float64))
        venv.unwrapped.state = np.stack(states, axis=1)
        return venv, venv.unwrapped.state.T.astype(np.float32)
    venv = gym.vector.SyncVectorEnv([lambda: make(task, continuous) for _ in range(episodes)])
    obs, _ = venv.reset(seed=[first_seed + i for i in range(episodes)])
    return venv, obs


def greedy_mean(model, task, normalizer=None, episodes=100, first_seed=EVAL_SEED, continuous=False):
    """The mean return of the model's greedy (deterministic) actions over the episodes, each
    episode's return counted to its own end; `continuous` for a learner of a continuous action."""
    venv, obs = evaluation_env(task, episodes, first_seed, continuous)
    returns = np.zeros(episodes)
    running = np.ones(episodes, dtype=bool)
    while running.any():
        seen = normalizer.normalize_obs(obs) if normalizer is not None else obs
        actions, _ = model.predict(seen, deterministic=True)
        obs, reward, term, trunc, _ = venv.step(actions)
        returns += np.where(running, reward, 0.0)
        running &= ~(term | trunc)
    venv.close()
    return float(returns.mean())


# Evaluated as a rollout starts; the others (DQN, SAC, TD3) every EVAL_INTERVAL steps.
ON_POLICY = {"ppo", "a2c"}


class Evaluate(BaseCallback):
    """Greedy evaluations every EVAL_INTERVAL steps, stopping at the first passing one unless
    told to train on. An on-policy learner is evaluated as a rollout starts, after the update of
    the steps so far, as ours is after its update; the DQN, SAC and TD3 every EVAL_INTERVAL
    steps."""

    def __init__(self, algo, task, start, full_budget):
        super().__init__()
        self.algo, self.task, self.start, self.full_budget = algo, task, start, full_budget
        self.spec = ZOO[(algo, task)]
        self.next_eval = self.spec["eval_interval"]
        self.solved_at = None
        self.best = -np.inf
        self.best_policy = None
        self.evals = []
        self.eval_seconds = 0.0
        self.go_on = True

    def evaluate(self):
        began = time.perf_counter()
        normalizer = self.training_env if self.spec["normalize"] else None
        mean = greedy_mean(self.model, self.task, normalizer, continuous=self.algo in CONTINUOUS)
        self.eval_seconds += time.perf_counter() - began
        if mean > self.best:
            self.best = mean
            self.best_policy = copy.deepcopy(self.model.policy.state_dict())
        self.evals.append((self.num_timesteps, mean))
        threshold = TASKS[self.task]["threshold"]
        if threshold is not None and mean >= threshold and self.solved_at is None:
            self.solved_at = (self.num_timesteps, time.perf_counter() - self.start,
                              self.eval_seconds)
            if not self.full_budget:
                self.go_on = False

    def _on_rollout_start(self):
        if self.algo in ON_POLICY and self.num_timesteps >= self.next_eval:
            self.next_eval += self.spec["eval_interval"]
            self.evaluate()

    def _on_step(self):
        if self.algo not in ON_POLICY and self.num_timesteps % self.spec["eval_interval"] == 0:
            self.evaluate()
        return self.go_on


def add_score(path, algo, task, seed, cb):
    """Adds one run to a `cartpole-rl/benchmark-scores` file: its score as ours is taken (the best
    evaluation's mean over the 100 episodes from EVAL_SEED), its steps and its evaluations."""
    try:
        with open(path) as f:
            scores = json.load(f)
    except FileNotFoundError:
        scores = dict(format="cartpole-rl/benchmark-scores", format_version=1,
                      learner=LEARNER[algo], runs=[])
    if scores["learner"] != LEARNER[algo]:
        sys.exit(f"{path} holds runs of {scores['learner']}, not {LEARNER[algo]}: "
                 "give each algorithm its own scores file")
    steps = cb.solved_at[0] if cb.solved_at else ZOO[(algo, task)]["total"]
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


def train_env(algo, task, seed):
    spec = ZOO[(algo, task)]
    continuous = algo in CONTINUOUS
    if spec["n_envs"] == 1 and not spec["normalize"]:
        env = make(task, continuous)
        env.reset(seed=seed)
        return env
    venv = make_vec_env(lambda: make(task, continuous), n_envs=spec["n_envs"], seed=seed)
    if spec["normalize"]:
        venv = VecNormalize(venv, gamma=spec["hp"].get("gamma", 0.99),
                            norm_reward=spec.get("norm_reward", True))
    return venv


def run_seed(algo, task, seed, full_budget):
    spec = ZOO[(algo, task)]
    env = train_env(algo, task, seed)
    start = time.perf_counter()
    model = ALGOS[algo]("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **spec["hp"])
    cb = Evaluate(algo, task, start, full_budget)
    model.learn(total_timesteps=spec["total"], callback=cb)
    wall = time.perf_counter() - start
    normalizer = model.get_env() if spec["normalize"] else None
    continuous = algo in CONTINUOUS
    final_fresh = greedy_mean(model, task, normalizer, first_seed=FRESH_SEED, continuous=continuous)
    best_fresh = None
    if cb.best_policy is not None:
        model.policy.load_state_dict(cb.best_policy)
        best_fresh = greedy_mean(model, task, normalizer, first_seed=FRESH_SEED, continuous=continuous)
    row = dict(
        seed=seed,
        solved=cb.solved_at is not None,
        env_steps=cb.solved_at[0] if cb.solved_at else None,
        wall_seconds=cb.solved_at[1] if cb.solved_at else wall,
        eval_seconds=cb.solved_at[2] if cb.solved_at else cb.eval_seconds,
        trained_env_steps=model.num_timesteps,
        total_wall_seconds=wall,
        best_mean=cb.best,
        final_mean=cb.evals[-1][1] if cb.evals else None,
        final_model_fresh_mean=final_fresh,
        best_model_fresh_mean=best_fresh,
    )
    return row, cb


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--algo", choices=sorted(ALGOS), default="dqn")
    parser.add_argument("--env", choices=sorted(TASKS), required=True)
    parser.add_argument("--seeds", default="0..3")
    parser.add_argument("--full-budget", action="store_true",
                        help="train every seed to its budget, not only to its first passing evaluation")
    parser.add_argument("--total-timesteps", type=int, help="a shorter budget (for a quick check)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--benchmark-scores", metavar="FILE",
                        help="add each run to this scores file for `cartpole benchmark --scores`")
    args = parser.parse_args()
    key = (args.algo, args.env)
    if key not in ZOO:
        have = ", ".join(t for a, t in ZOO if a == args.algo)
        sys.exit(f"no settings for SB3 {args.algo.upper()} on {args.env}; it runs on: {have}")
    if args.total_timesteps:
        ZOO[key] = dict(ZOO[key], total=args.total_timesteps)
    torch.set_num_threads(1)
    a, b = (int(x) for x in args.seeds.split(".."))
    rows = []
    for seed in range(a, b):
        row, cb = run_seed(args.algo, args.env, seed, args.full_budget)
        rows.append(row)
        if args.benchmark_scores:
            add_score(args.benchmark_scores, args.algo, args.env, seed, cb)
        print(json.dumps(row), file=sys.stderr, flush=True)
    solved = [r for r in rows if r["solved"]]

    def median(key, over):
        values = [r[key] for r in over if r[key] is not None]
        return statistics.median(values) if values else None

    summary = dict(
        algo=args.algo,
        env=args.env,
        seeds=args.seeds,
        settings=NOTES.get(key, "the RL Zoo's"),
        budget=ZOO[key]["total"],
        eval_interval=ZOO[key]["eval_interval"],
        full_budget=args.full_budget,
        versions=dict(
            stable_baselines3=__import__("stable_baselines3").__version__,
            gymnasium=gym.__version__,
            torch=torch.__version__,
        ),
        solved=len(solved),
        runs=len(rows),
        median_env_steps=median("env_steps", solved),
        median_wall_seconds=median("wall_seconds", solved),
        median_eval_seconds=median("eval_seconds", solved),
        median_best_mean=median("best_mean", rows),
        median_final_model_fresh_mean=median("final_model_fresh_mean", rows),
        median_best_model_fresh_mean=median("best_model_fresh_mean", rows),
        rows=rows,
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{args.env}: SB3 {args.algo.upper()} solved {summary['solved']}/{summary['runs']} "
            f"seeds; median env steps {summary['median_env_steps']}, median wall s "
            f"{summary['median_wall_seconds']}, median best evaluation {summary['median_best_mean']:.1f}"
        )


if __name__ == "__main__":
    main()
