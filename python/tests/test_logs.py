"""Training logs read back by TensorBoard's own reader: the scalars under Stable-Baselines3's
names, their values against the run's metrics.jsonl and evaluations, progress.csv beside them,
and a resumed run whose logs are those of a run never stopped."""

from __future__ import annotations

import json
import pathlib
import struct
import subprocess

import numpy as np
import pandas as pd
import pytest

import cartpole_rl

event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
from tensorboard.compat.proto import event_pb2  # noqa: E402
from tensorboard.compat.tensorflow_stub.pywrap_tensorflow import masked_crc32c  # noqa: E402

SB3_NAMES = {
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "rollout/exploration_rate",
    "train/loss",
    "train/learning_rate",
    "time/fps",
    "time/episodes",
    "eval/mean_reward",
}

#: Never solved, so that every run uses its budget.
UNSOLVED = {"eval_threshold": 1e9}


def scalars(folder: pathlib.Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar series in `folder`, as TensorBoard shows them (orphaned points purged)."""
    acc = event_accumulator.EventAccumulator(str(folder), size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def metrics(folder: pathlib.Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "metrics.jsonl").read_text().splitlines()]


def window(values, size=100):
    return [float(np.mean(values[max(0, i - size + 1) : i + 1])) for i in range(len(values))]


def f32(values):
    return np.asarray(values, dtype=np.float32).tolist()


def test_tensorboard_reads_sb3s_scalars_with_the_runs_values(tmp_path):
    result = cartpole_rl.train_dqn(
        seeds=range(2), out=tmp_path / "r", total_timesteps=3000, overrides=UNSOLVED, log=["tensorboard", "csv"]
    )
    for row in result["rows"]:
        folder = pathlib.Path(row["out"])
        assert len(list(folder.glob("events.out.tfevents.*"))) == 1
        tb = scalars(folder)
        assert set(tb) == SB3_NAMES
        lines = metrics(folder)
        steps = [line["env_steps"] for line in lines]
        returns = [line["episode_return"] for line in lines]
        lengths = np.diff([0] + steps).tolist()
        assert [s for s, _ in tb["rollout/ep_rew_mean"]] == steps
        assert [v for _, v in tb["rollout/ep_rew_mean"]] == f32(window(returns))
        assert [v for _, v in tb["rollout/ep_len_mean"]] == f32(window(lengths))
        assert [v for _, v in tb["rollout/exploration_rate"]] == f32([line["epsilon"] for line in lines])
        assert [v for _, v in tb["time/episodes"]] == list(range(1, len(lines) + 1))
        learned = [(line["env_steps"], line["loss"]) for line in lines if line["loss"] is not None]
        assert 0 < len(learned) < len(lines), "no loss before learning starts"
        assert tb["train/loss"] == [(s, v) for s, v in zip([s for s, _ in learned], f32([v for _, v in learned]))]
        assert {v for _, v in tb["train/learning_rate"]} == set(f32([result["config"]["learning_rate"]]))
        evaluations = row["evaluations"]
        assert tb["eval/mean_reward"] == list(
            zip(evaluations["env_steps"].tolist(), f32(evaluations["mean"]))
        )
        # progress.csv: the same records, one row each, at full precision.
        csv = pd.read_csv(folder / "progress.csv")
        episodes = csv[csv["rollout/ep_rew_mean"].notna()]
        assert episodes["time/total_timesteps"].tolist() == steps
        np.testing.assert_allclose(episodes["rollout/ep_rew_mean"], window(returns), rtol=1e-15)
        evals = csv[csv["eval/mean_reward"].notna()]
        assert evals["time/total_timesteps"].tolist() == evaluations["env_steps"].tolist()
        np.testing.assert_allclose(evals["eval/mean_reward"], evaluations["mean"], rtol=1e-15)


def append_event(path: pathlib.Path, step: int, tag: str, value: float) -> None:
    """Appends one scalar event as TensorBoard's writer frames it."""
    event = event_pb2.Event(wall_time=0.0, step=step)
    event.summary.value.add(tag=tag, simple_value=value)
    data = event.SerializeToString()
    header = struct.pack("<Q", len(data))
    with path.open("ab") as f:
        f.write(header + struct.pack("<I", masked_crc32c(header)) + data + struct.pack("<I", masked_crc32c(data)))


def test_a_resumed_run_logs_what_a_run_never_stopped_logs(cartpole_bin, tmp_path):
    def interrupt(event):
        if event["kind"] == "progress" and event["env_steps"] > 1000:
            raise KeyboardInterrupt

    logs = ["tensorboard", "csv"]
    with pytest.raises(KeyboardInterrupt):
        cartpole_rl.train_dqn(
            seeds=0, out=tmp_path / "parted", total_timesteps=2_000_000, overrides=UNSOLVED,
            log=logs, callback=interrupt, progress_interval=0.02,
        )
    folder = tmp_path / "parted" / "seed-0"
    stopped = json.loads((folder / "last" / "checkpoint.json").read_text())["counters"]["env_steps"]
    budget = stopped + 1500
    # What a process killed after its last checkpoint leaves: points past it, and a torn CSV line.
    (events,) = folder.glob("events.out.tfevents.*")
    append_event(events, stopped + 100, "rollout/ep_rew_mean", 1e6)
    with (folder / "progress.csv").open("a") as f:
        f.write(f"{stopped + 100},99,1,1e6,1,0.5,,0.001,\n{stopped + 200},100")
    subprocess.run(
        [str(cartpole_bin), "train-dqn", "--resume", str(folder), "--total-timesteps", str(budget)],
        cwd=tmp_path, check=True, capture_output=True,
    )
    straight = cartpole_rl.train_dqn(
        seeds=0, out=tmp_path / "straight", total_timesteps=budget, overrides=UNSOLVED, log=logs
    )
    other = pathlib.Path(straight["rows"][0]["out"])
    assert metrics(folder)[-1]["env_steps"] == metrics(other)[-1]["env_steps"]
    resumed, whole = scalars(folder), scalars(other)
    for series in (resumed, whole):
        del series["time/fps"]  # wall-clock
    assert resumed == whole
    drop = ["time/fps"]
    a = pd.read_csv(folder / "progress.csv").drop(columns=drop)
    b = pd.read_csv(other / "progress.csv").drop(columns=drop)
    pd.testing.assert_frame_equal(a, b)


def test_train_q_writes_its_logs_beside_each_table(cartpole_bin, tmp_path):
    result = cartpole_rl.train_q(seeds=range(2), out=tmp_path / "q", log="tensorboard,csv")
    for row in result["rows"]:
        folder = tmp_path / "q" / f"seed-{row['seed']}"
        tb = scalars(folder)
        assert set(tb) == SB3_NAMES - {"train/loss", "eval/mean_reward"}
        lengths = row["episode_lengths"].tolist()
        assert [s for s, _ in tb["rollout/ep_len_mean"]] == np.cumsum(lengths).tolist()
        assert [v for _, v in tb["rollout/ep_rew_mean"]] == f32(window(row["episode_returns"].tolist()))
        assert len(pd.read_csv(folder / "progress.csv")) == row["episodes"]
    # The command line's train-q: the folder named by --out without its extension.
    subprocess.run(
        [str(cartpole_bin), "train-q", "--seed", "1", "--out", "t.json", "--log", "csv"],
        cwd=tmp_path, check=True, capture_output=True,
    )
    csv = pd.read_csv(tmp_path / "t" / "progress.csv")
    assert csv["time/total_timesteps"].tolist() == np.cumsum(result["rows"][1]["episode_lengths"]).tolist()


def test_an_unknown_log_format_is_refused_by_name(cartpole_bin, tmp_path):
    with pytest.raises(ValueError, match="unknown log format 'tensorbord'"):
        cartpole_rl.train_dqn(seeds=0, out=tmp_path / "x", log="tensorbord")
    cli = subprocess.run(
        [str(cartpole_bin), "train-dqn", "--log", "tensorbord", "--out", "x"], cwd=tmp_path, capture_output=True, text=True
    )
    assert cli.returncode != 0 and "unknown log format 'tensorbord'" in cli.stderr


PG_NAMES = {
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/entropy_loss",
    "train/approx_kl",
    "train/clip_fraction",
    "train/clip_range",
    "train/explained_variance",
    "train/learning_rate",
    "train/n_updates",
    "time/fps",
    "time/episodes",
    "eval/mean_reward",
}


def test_a_ppo_runs_logs_read_back_with_sb3s_names_and_its_metrics_values(tmp_path):
    result = cartpole_rl.train_ppo(seeds=range(1), out=tmp_path / "ppo", total_timesteps=5120,
                                   overrides=UNSOLVED, log="tensorboard,csv")
    run = pathlib.Path(result["rows"][0]["out"])
    series = scalars(run)
    assert set(series) == PG_NAMES
    lines = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) == 20  # 5,120 steps of 8 lanes x 32
    for name in ["policy_gradient_loss", "value_loss", "entropy_loss", "approx_kl", "clip_fraction",
                 "explained_variance", "learning_rate", "clip_range"]:
        steps, values = zip(*series[f"train/{name}"])
        assert list(steps) == [l["env_steps"] for l in lines], name
        # TensorBoard keeps float32.
        assert np.allclose(values, [l[name] for l in lines], rtol=1e-6), name
    assert [v for _, v in series["train/n_updates"]] == [20.0 * (i + 1) for i in range(20)]
    evals = [(l["env_steps"], l["eval_mean"]) for l in lines if "eval_mean" in l]
    assert [s for s, _ in series["eval/mean_reward"]] == [s for s, _ in evals]
    csv = pd.read_csv(run / "progress.csv")
    assert list(csv["time/total_timesteps"]) == [l["env_steps"] for l in lines]
    assert set(csv.columns) - {"time/total_timesteps"} == PG_NAMES
