"""The peer script (`scripts/sb3_peers.py`): its batched evaluation plays exactly the episodes
of a one-environment-at-a-time loop, and each algorithm runs a short budget into a scores file
that `cartpole benchmark --scores` reads beside our learners."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np

from conftest import REPO

SPEC = importlib.util.spec_from_file_location("sb3_peers", REPO / "scripts" / "sb3_peers.py")
peers = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(peers)


class Lean:
    """A controller with a model's `predict`: push towards where the pole (or the first link)
    is falling, so that episodes last long and some reach their time limit."""

    def __init__(self, index, actions):
        self.index, self.actions = index, actions

    def predict(self, obs, deterministic=True):
        obs = np.atleast_2d(obs)
        falling = obs[:, self.index[0]] + 0.5 * obs[:, self.index[1]] > 0
        return np.where(falling, self.actions - 1, 0).astype(np.int64), None


def loop_mean(model, task, episodes):
    returns = []
    for i in range(episodes):
        env = peers.make(task)
        obs, _ = env.reset(seed=peers.EVAL_SEED + i)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, term, trunc, _ = env.step(int(action[0]))
            total += reward
            done = term or trunc
        returns.append(total)
    return float(np.mean(returns))


def test_the_batched_evaluation_plays_the_episodes_of_a_loop():
    cases = [("cartpole", Lean((2, 3), 2)), ("acrobot", Lean((4, 5), 3))]
    for task, model in cases:
        batched = peers.greedy_mean(model, task, episodes=20)
        assert batched == loop_mean(model, task, 20), task
    # Long episodes, some truncated: the comparison covers whole episodes, not first steps.
    assert peers.greedy_mean(cases[0][1], "cartpole", episodes=20) > 100


def test_each_algorithm_runs_into_a_scores_file_the_benchmark_reads(tmp_path, cartpole_bin):
    files = []
    for algo in ["dqn", "ppo", "a2c"]:
        scores = tmp_path / f"sb3-{algo}.json"
        out = subprocess.run(
            [sys.executable, str(REPO / "scripts" / "sb3_peers.py"), "--algo", algo, "--env",
             "cartpole", "--seeds", "0..1", "--total-timesteps", "3000", "--json",
             "--benchmark-scores", str(scores)],
            capture_output=True, text=True, check=True,
        )
        summary = json.loads(out.stdout)
        assert summary["algo"] == algo and summary["runs"] == 1, summary
        row = summary["rows"][0]
        assert row["trained_env_steps"] >= 2_500, row
        assert row["best_mean"] is not None and row["final_model_fresh_mean"] > 0, row
        run = json.loads(scores.read_text())["runs"][0]
        assert (run["task"], run["seed"]) == ("cartpole", 0)
        assert run["evaluations"], run
        files.append(scores)
    out = subprocess.run(
        [str(cartpole_bin), "benchmark", "--seeds", "0..1", "--tasks", "cartpole", "--threads",
         "1", "--json", *[a for f in files for a in ("--scores", str(f))]],
        capture_output=True, text=True, check=True, cwd=tmp_path,
    )
    cells = {c["learner"]: c for c in json.loads(out.stdout)["cells"]}
    for algo in ["DQN", "PPO", "A2C"]:
        cell = cells[f"Stable-Baselines3 {algo}"]
        assert (cell["task"], cell["runs"]) == ("cartpole", 1), cell
    assert {"DQN", "tabular Q-learning"} <= set(cells)


def test_sac_and_td3_run_on_pendulum_into_scores_files_the_benchmark_reads(tmp_path, cartpole_bin):
    # One evaluation at 2,000 steps (TD3's learning starts at 10,000, so it acts at random).
    files = []
    for algo in ["sac", "td3"]:
        scores = tmp_path / f"sb3-{algo}.json"
        out = subprocess.run(
            [sys.executable, str(REPO / "scripts" / "sb3_peers.py"), "--algo", algo, "--env",
             "pendulum", "--seeds", "0..1", "--total-timesteps", "2000", "--full-budget", "--json",
             "--benchmark-scores", str(scores)],
            capture_output=True, text=True, check=True,
        )
        summary = json.loads(out.stdout)
        assert summary["algo"] == algo and summary["runs"] == 1, summary
        row = summary["rows"][0]
        assert row["trained_env_steps"] == 2_000, row
        # Pendulum's returns are negative: a greedy mean is in its range.
        assert -2000.0 < row["final_model_fresh_mean"] < 0.0, row
        run = json.loads(scores.read_text())["runs"][0]
        assert (run["task"], run["seed"]) == ("pendulum", 0)
        assert [s for s, _ in run["evaluations"]] == [2000], run
        files.append(scores)
    out = subprocess.run(
        [str(cartpole_bin), "benchmark", "--seeds", "0..1", "--tasks", "pendulum", "--learners", "ppo",
         "--threads", "1", "--json", *[a for f in files for a in ("--scores", str(f))]],
        capture_output=True, text=True, check=True, cwd=tmp_path,
    )
    cells = {c["learner"]: c for c in json.loads(out.stdout)["cells"]}
    for algo in ["SAC", "TD3"]:
        cell = cells[f"Stable-Baselines3 {algo}"]
        assert (cell["task"], cell["runs"]) == ("pendulum", 1), cell
    assert "PPO" in cells
