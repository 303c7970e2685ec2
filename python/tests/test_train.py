"""Training from Python: the same per-seed results as the command line, every form of config,
the command line's refusals, progress, the GIL released, and a clean stop on Ctrl-C."""

from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import cartpole_rl

#: The fields of a seed's row that do not depend on the machine's speed.
EXACT = ("seed", "solved", "env_steps", "gradient_steps", "episodes", "best_mean", "interrupted", "error")

BUDGET = 5000


def cli_json(cartpole_bin, *args, cwd):
    out = subprocess.run(
        [str(cartpole_bin), *args, "--json"], cwd=cwd, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def exact(rows):
    return [{k: row[k] for k in EXACT} for row in rows]


def test_train_dqn_gives_the_command_lines_per_seed_results(cartpole_bin, tmp_path):
    cli = cli_json(
        cartpole_bin, "train-dqn", "--seeds", "0..4", "--total-timesteps", str(BUDGET), "--out", "cli",
        cwd=tmp_path,
    )
    py = cartpole_rl.train_dqn(seeds=range(4), out=tmp_path / "py", total_timesteps=BUDGET)
    assert exact(py["rows"]) == exact(cli["rows"])
    assert py["solved"] == cli["solved"] and py["budget"] == BUDGET == cli["budget"]
    assert py["env_steps_all"] == cli["env_steps_all"]
    assert py["env_steps_iqm"] == cli["env_steps_iqm"]
    assert py["env"] == "cartpole" and py["config"]["total_timesteps"] == BUDGET
    # One training per seed gives the same results as the populations.
    alone = cartpole_rl.train_dqn(seeds=range(4), out=tmp_path / "alone", total_timesteps=BUDGET, population=1)
    assert exact(alone["rows"]) == exact(py["rows"])


def test_each_row_carries_its_folder_curve_and_evaluations(tmp_path):
    result = cartpole_rl.train_dqn(seeds=[3, 4], out=tmp_path / "r", total_timesteps=BUDGET)
    assert [r["seed"] for r in result["rows"]] == [3, 4]
    for row in result["rows"]:
        folder = pathlib.Path(row["out"])
        assert folder == tmp_path / "r" / f"seed-{row['seed']}"
        assert (folder / "last" / "checkpoint.json").is_file()
        evals = row["evaluations"]
        assert set(evals) == set(cartpole_rl.train.EVALUATION_FIELDS)
        assert evals["mean"].dtype == np.float64 and evals["env_steps"].dtype == np.int64
        assert len(evals["mean"]) >= 1 and np.all(np.diff(evals["env_steps"]) > 0)
        # best/ holds the highest evaluation until the run is solved, then the solving one (the
        # last, as the run stops there).
        best = len(evals["mean"]) - 1 if row["solved"] else int(np.argmax(evals["mean"]))
        assert row["best_mean"] == evals["mean"][best]
        if row["solved"]:
            assert evals["env_steps"][-1] == row["env_steps"]
        # The last and best evaluations are the ones the run folder's checkpoints hold.
        for kept, index in (("last", -1), ("best", best)):
            saved = json.loads((folder / kept / "checkpoint.json").read_text())["evaluation"]
            assert saved["mean"] == evals["mean"][index] and saved["env_steps"] == evals["env_steps"][index]
        assert isinstance(row["episode_returns"], np.ndarray) and len(row["episode_returns"]) > 0
    pd = pytest.importorskip("pandas")
    frame = pd.DataFrame(result["rows"])
    assert list(frame["seed"]) == [3, 4]


def test_a_config_by_name_by_file_and_as_a_dict_train_alike(tmp_path):
    tomllib = pytest.importorskip("tomllib")
    shipped = (pathlib.Path(__file__).resolve().parents[2] / "configs" / "dqn-acrobot.toml").read_text()
    (tmp_path / "mine.toml").write_text(shipped)
    common = dict(seeds=range(2), total_timesteps=3000)
    by_name = cartpole_rl.train_dqn(config="dqn-acrobot", out=tmp_path / "a", **common)
    by_file = cartpole_rl.train_dqn(config=tmp_path / "mine.toml", out=tmp_path / "b", **common)
    by_dict = cartpole_rl.train_dqn(config=tomllib.loads(shipped), out=tmp_path / "c", **common)
    by_task = cartpole_rl.train_dqn(task="acrobot", out=tmp_path / "d", **common)
    assert by_name["env"] == "acrobot"
    for other in (by_file, by_dict, by_task):
        assert exact(other["rows"]) == exact(by_name["rows"])
        assert other["config"] == by_name["config"]
    changed = cartpole_rl.train_dqn(
        task="acrobot", out=tmp_path / "e", overrides={"learning_rate": 0.01}, **common
    )
    assert changed["config"]["learning_rate"] == 0.01
    assert changed["config"]["batch_size"] == by_name["config"]["batch_size"]


def refusal(cartpole_bin, cwd, *args):
    """The command line's error message (after `error: `) for a refused command."""
    out = subprocess.run([str(cartpole_bin), *args], cwd=cwd, capture_output=True, text=True)
    assert out.returncode != 0
    return out.stderr.strip().removeprefix("error: ").splitlines()[0]


def test_bad_configs_are_refused_with_the_command_lines_messages(cartpole_bin, tmp_path):
    # A value out of range: the same sentence, the config named by its source.
    (tmp_path / "bad.toml").write_text("gamma = 2.0\n")
    cli = refusal(cartpole_bin, tmp_path, "train-dqn", "--config", "bad.toml", "--out", "x")
    with pytest.raises(ValueError) as e:
        cartpole_rl.train_dqn(config=tmp_path / "bad.toml", out=tmp_path / "x")
    assert str(e.value).replace(str(tmp_path / "bad.toml"), "bad.toml") == cli
    with pytest.raises(ValueError) as e:
        cartpole_rl.train_dqn(config={"gamma": 2.0}, out=tmp_path / "x")
    assert str(e.value) == cli.replace("'bad.toml'", "'<dict>'")
    # Another task's config.
    cli = refusal(cartpole_bin, tmp_path, "train-dqn", "--env", "acrobot", "--config", "dqn", "--out", "x")
    with pytest.raises(ValueError) as e:
        cartpole_rl.train_dqn(task="acrobot", config="dqn", out=tmp_path / "x")
    assert str(e.value) == cli.replace("--env", "task")
    # Unknown keys and tasks, bad seeds and counts.
    with pytest.raises(ValueError, match="unknown field `learning_rat`"):
        cartpole_rl.train_dqn(overrides={"learning_rat": 0.1}, out=tmp_path / "x")
    with pytest.raises(ValueError, match="unknown task 'lunar-lander'; the tasks are: cartpole, acrobot"):
        cartpole_rl.train_dqn(task="lunar-lander", out=tmp_path / "x")
    with pytest.raises(ValueError, match="there is no shipped dqn config for pendulum"):
        cartpole_rl.train_dqn(task="pendulum", out=tmp_path / "x")
    with pytest.raises(ValueError, match="'batch_size' is None"):
        cartpole_rl.train_dqn(config={"batch_size": None}, out=tmp_path / "x")
    with pytest.raises(ValueError, match="no such file, and it names none of the built-in configs"):
        cartpole_rl.train_dqn(config="nonesuch", out=tmp_path / "x")
    with pytest.raises(ValueError, match="empty"):
        cartpole_rl.train_dqn(seeds=range(3, 3), out=tmp_path / "x")
    with pytest.raises(ValueError, match="step 1"):
        cartpole_rl.train_dqn(seeds=range(0, 10, 2), out=tmp_path / "x")
    with pytest.raises(ValueError, match="consecutive"):
        cartpole_rl.train_dqn(seeds=[1, 5], out=tmp_path / "x")
    with pytest.raises(ValueError, match="threads must be at least 1"):
        cartpole_rl.train_dqn(threads=0, out=tmp_path / "x")
    with pytest.raises(TypeError, match="config must be"):
        cartpole_rl.train_dqn(config=3, out=tmp_path / "x")
    with pytest.raises(ValueError, match="population is a DQN setting"):
        cartpole_rl._core.train_q(json.dumps(dict(
            task=None, config=None, table=None, overrides=None, seeds="0..1", out=str(tmp_path / "x"),
            threads=None, population=2, overwrite=False, interval=0.1)))
    assert not (tmp_path / "x").exists(), "nothing is written for a refused run"
    # An earlier result is refused as on the command line, and replaced with overwrite.
    cartpole_rl.train_dqn(out=tmp_path / "done", total_timesteps=1500)
    with pytest.raises(FileExistsError, match="earlier result"):
        cartpole_rl.train_dqn(out=tmp_path / "done", total_timesteps=1500)
    cartpole_rl.train_dqn(out=tmp_path / "done", total_timesteps=1500, overwrite=True)


def test_progress_reaches_the_callback_and_the_gil_is_released(tmp_path):
    events = []
    ticks = [0]
    running = threading.Event()

    def spin():
        while not running.is_set():
            ticks[0] += 1
            time.sleep(0.001)

    spinner = threading.Thread(target=spin)
    spinner.start()
    try:
        result = cartpole_rl.train_dqn(
            seeds=range(3), out=tmp_path / "r", total_timesteps=BUDGET, callback=events.append,
            progress_interval=0.05,
        )
    finally:
        running.set()
        spinner.join()
    seeds = [e["row"]["seed"] for e in events if e["kind"] == "seed"]
    assert sorted(seeds) == [0, 1, 2]
    progress = [e for e in events if e["kind"] == "progress"]
    assert progress[-1]["finished"] and progress[-1]["seeds_done"] == 3
    assert progress[-1]["solved"] == result["solved"]
    assert all(a["env_steps"] <= b["env_steps"] for a, b in zip(progress, progress[1:]))
    # Another Python thread ran while the seeds trained.
    assert ticks[0] > 20


def test_an_exception_in_the_callback_stops_training_with_resumable_checkpoints(cartpole_bin, tmp_path):
    def interrupt(event):
        if event["kind"] == "progress" and event["episodes"] > 3:
            raise KeyboardInterrupt

    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        cartpole_rl.train_dqn(
            seeds=range(2), out=tmp_path / "r", total_timesteps=2_000_000, callback=interrupt,
            overrides={"eval_threshold": 1e9}, progress_interval=0.02,
        )
    assert time.perf_counter() - started < 60
    for seed in range(2):
        folder = tmp_path / "r" / f"seed-{seed}"
        saved = json.loads((folder / "last" / "checkpoint.json").read_text())
        assert 0 < saved["counters"]["env_steps"] < 2_000_000
        resumed = cli_json(
            cartpole_bin, "train-dqn", "--resume", str(folder), "--total-timesteps",
            str(saved["counters"]["env_steps"] + 500), cwd=tmp_path,
        )
        assert resumed["counters"]["env_steps"] == saved["counters"]["env_steps"] + 500


SCRIPT = textwrap.dedent(
    """
    import sys, cartpole_rl
    def started(event):
        if event["kind"] == "progress" and event["episodes"] > 0:
            print("training", flush=True)
    cartpole_rl.train_dqn(seeds=range(2), out=sys.argv[1], total_timesteps=2_000_000,
                          overrides={"eval_threshold": 1e9}, callback=started,
                          progress_interval=0.02)
    """
)


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT is POSIX")
def test_ctrl_c_stops_every_seed_cleanly(tmp_path):
    out = tmp_path / "r"
    child = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == "training"
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=60)
    finally:
        child.kill()
    assert child.returncode != 0
    assert "KeyboardInterrupt" in err
    for seed in range(2):
        saved = json.loads((out / f"seed-{seed}" / "last" / "checkpoint.json").read_text())
        assert 0 < saved["counters"]["env_steps"] < 2_000_000
    assert not list(out.glob("*.lock*")), "the lock is released"


def test_train_q_gives_the_command_lines_results_per_seed(cartpole_bin, tmp_path):
    result = cartpole_rl.train_q(seeds=range(3), out=tmp_path / "q")
    assert result["env"] == "cartpole" and len(result["rows"]) == 3
    for row in result["rows"]:
        cli = cli_json(cartpole_bin, "train-q", "--seed", str(row["seed"]), "--out", f"{row['seed']}.json", cwd=tmp_path)
        assert row["solved"] == cli["solved"]
        assert row["episodes_to_solve"] == cli["solved_after_episodes"]
        assert (row["episodes"], row["steps"], row["best_q"]) == (cli["episodes"], cli["steps"], cli["best_q"])
        saved = json.loads(pathlib.Path(row["out"]).read_text())
        assert saved["seed"] == row["seed"] and saved["result"]["episodes"] == row["episodes"]
        assert len(row["episode_returns"]) == row["episodes"] == len(row["episode_lengths"])
        assert row["episode_lengths"].sum() == row["steps"]
    acrobot = cartpole_rl.train_q(task="acrobot", seeds=1, out=tmp_path / "qa", overrides={"max_episodes": 20})
    assert acrobot["env"] == "acrobot" and acrobot["rows"][0]["episodes"] == 20
    with pytest.raises(ValueError, match="trains on acrobot but task says cartpole"):
        cartpole_rl.train_q(task="cartpole", config="qlearning-acrobot", out=tmp_path / "x")
    with pytest.raises(ValueError, match="gamma is 2"):
        cartpole_rl.train_q(config={"gamma": 2.0}, out=tmp_path / "x")
    # A trained table is a policy.
    policy = cartpole_rl.load_policy(result["rows"][0]["out"])
    assert policy.kind == "Q-table"


def test_a_progress_bar_is_shown_when_asked_for(tmp_path, capsys, monkeypatch):
    # Without tqdm, the bar is a line on standard error, rewritten in place.
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    cartpole_rl.train_dqn(seeds=range(2), out=tmp_path / "r", total_timesteps=1500, progress=True)
    err = capsys.readouterr().err
    assert "\rseeds 2/2, solved" in err and err.endswith("\n")
    cartpole_rl.train_dqn(seeds=5, out=tmp_path / "one", total_timesteps=1500, progress=True)
    assert "\rsteps " in capsys.readouterr().err
    cartpole_rl.train_dqn(seeds=range(2), out=tmp_path / "quiet", total_timesteps=1500, progress=False)
    assert capsys.readouterr().err == ""


def test_train_ppo_a2c_and_reinforce_give_the_command_lines_per_seed_results(cartpole_bin, tmp_path):
    fields = ("seed", "solved", "env_steps", "updates", "best_mean", "error")
    for method, train, budget in [
        ("ppo", cartpole_rl.train_ppo, 5120),
        ("a2c", cartpole_rl.train_a2c, 5120),
        ("reinforce", cartpole_rl.train_reinforce, 3000),
    ]:
        cli = cli_json(
            cartpole_bin, "train-pg", "--method", method, "--seeds", "0..2", "--total-timesteps", str(budget),
            "--out", f"cli-{method}", cwd=tmp_path,
        )
        py = train(seeds=range(2), out=tmp_path / method, total_timesteps=budget, population=1)
        assert [{k: r[k] for k in fields} for r in py["rows"]] == [{k: r[k] for k in fields} for r in cli["rows"]]
        assert py["config"]["method"]["kind"] == method and py["config"]["total_timesteps"] == budget
        # Each seed's folder holds a checkpoint that is a policy.
        policy = cartpole_rl.load_policy(py["rows"][0]["out"])
        assert policy.kind == "DQN"  # a network checkpoint
        assert policy.learner == {"ppo": "PPO", "a2c": "A2C", "reinforce": "REINFORCE"}[method]
    with pytest.raises(ValueError, match="the config's \\[method\\] is a2c, not ppo"):
        cartpole_rl.train_ppo(config="a2c", out=tmp_path / "x")
    with pytest.raises(ValueError, match="gamma is 2"):
        cartpole_rl.train_ppo(config={"gamma": 2.0}, out=tmp_path / "x")


@pytest.mark.parametrize("method, hidden, learning_starts, outputs", [
    ("sac", "[256, 256]", 100, 2),  # the mean and the log standard deviation, squashed by tanh
    ("td3", "[400, 300]", 10000, 1),  # the action before tanh
])
def test_train_sac_and_td3_give_the_command_lines_per_seed_results_and_act_with_the_tanh_of_their_first_output(
        cartpole_bin, tmp_path, method, hidden, learning_starts, outputs):
    fields = ("seed", "solved", "env_steps", "updates", "best_mean", "error")
    # [method] has no kind, so it merges over the config's (one with a kind would replace it whole).
    small = {"total_timesteps": 400, "eval_interval": 200, "eval_episodes": 5,
             "policy_network": {"hidden": [16, 16], "activation": "relu"},
             "value_network": {"hidden": [16, 16], "activation": "relu"},
             "method": {"batch_size": 32, "buffer_size": 1000, "learning_starts": 100}}
    cfg = tmp_path / f"{method}.toml"
    base = subprocess.run([cartpole_bin, "config", "show", f"{method}-pendulum"], check=True, capture_output=True,
                          text=True).stdout
    base = re.sub(r"buffer_size = \d+", "buffer_size = 1000", base)
    base = (base.replace("total_timesteps = 20000", "total_timesteps = 400")
            .replace("eval_interval = 2000", "eval_interval = 200")
            .replace("eval_episodes = 100", "eval_episodes = 5")
            .replace(f"hidden = {hidden}", "hidden = [16, 16]")
            .replace("batch_size = 256", "batch_size = 32")
            .replace(f"learning_starts = {learning_starts}", "learning_starts = 100"))
    cfg.write_text(base)
    cli = cli_json(cartpole_bin, "train-pg", "--config", str(cfg), "--seeds", "0..2", "--out", f"cli-{method}",
                   cwd=tmp_path)
    train = getattr(cartpole_rl, f"train_{method}")
    py = train(task="pendulum", overrides=small, seeds=range(2), out=tmp_path / method, population=1)
    assert [{k: r[k] for k in fields} for r in py["rows"]] == [{k: r[k] for k in fields} for r in cli["rows"]]
    assert py["config"]["method"]["kind"] == method
    policy = cartpole_rl.load_policy(py["rows"][0]["out"])
    assert (policy.task, policy.learner, policy.continuous) == ("pendulum", method.upper(), (-2.0, 2.0))
    obs = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 1.0]], dtype=np.float32)
    raw = policy.outputs(obs)
    assert raw.shape == (2, outputs)
    squashed = (np.float32(-2.0) + np.float32(0.5) * (np.tanh(raw[:, 0]) + np.float32(1.0)) * np.float32(4.0))
    assert np.allclose(policy.act_continuous(obs).ravel(), squashed, atol=1e-6)
    with pytest.raises(ValueError, match=f"{method.upper()} learns a task's continuous action, and cartpole has none"):
        train(config={"method": {"kind": method}}, out=tmp_path / "x")
