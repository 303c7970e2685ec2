#!/usr/bin/env python3
"""Regenerates docs/results.md: reruns every headline figure on the machine at hand and rewrites
the page, with the date, CPU, core count and versions at its top and, beside every figure, the
command that printed it.

    cargo build --release
    python3 scripts/results.py                     # the Rust figures (about 70 minutes on 2 cores, the benchmark the longest part)
    python3 scripts/results.py --python target/ci-python/bin/python
        # also the reference environments' step rates and the Python package beside Gymnasium,
        # with an interpreter that has gymnasium, gymnasium-cartpole-swingup and cartpole_rl
    python3 scripts/results.py --python PY --sb3   # also Stable-Baselines3's DQN on the same
        # seeds (scripts/sb3_peers.py; hours on a CPU)

It runs the release binary (target/release/cartpole, or $CARTPOLE) in a temporary folder, so
nothing it trains is left behind, and writes docs/results.md only when every part succeeded
(to a temporary file, then renamed). Sections whose Python packages are missing say so on the
page instead of giving a figure.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Seeds the default DQN config was judged on, apart from those it was chosen on (0..100); the
# benchmark takes its own default seeds, apart from every task's.
CARTPOLE_SEEDS = "1000..1100"
POPULATION_SEEDS = "1000..1100"
# `cartpole benchmark`'s default seeds.
BENCHMARK_SEEDS = "20000..20020"
# Seeds no learner's config was chosen on (the neuroevolution and imitation configs were set by
# hand looking at seeds 0..10 and 1000..1010): every learner and LQR side by side.
OTHERS_SEEDS = "3000..3100"
PG_FEW_SEEDS = "1000..1010"
# PPO and Stable-Baselines3's PPO side by side: the first of the PPO config's held-out seeds.
PG_SB3_SEEDS = "1000..1005"
# The reality gap's seeds (its arms' configs were not tuned on any).
GAP_SEEDS = "0..100"
# Every learner's models on 10,000-step episodes: seeds no learner's config was chosen on.
LONG_SEEDS = "3000..3020"
# The other tasks' DQNs trained on to their budgets (their configs were chosen on 100..120).
OTHER_TASK_SEEDS = "1000..1010"


def run(cmd: list[str], cwd: Path, timeout: float = 7200) -> tuple[str, float]:
    """Runs a command, returning its stdout and wall seconds; stops the script if it fails."""
    print("$ " + " ".join(cmd), file=sys.stderr, flush=True)
    start = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - start
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return p.stdout, wall


def shown(cmd: list[str]) -> str:
    """The command as a user types it: `cartpole ...` or `python scripts/...`, no temp paths."""
    words = []
    for w in cmd:
        if w == str(CARTPOLE):
            w = "cartpole"
        elif w.startswith(str(ROOT) + "/"):
            w = w[len(str(ROOT)) + 1 :]
        elif w == PYTHON:
            w = "python"
        elif w == sys.executable:
            w = "python3"
        words.append(shlex.quote(w))
    return "`" + " ".join(words) + "`"


def iqr(q, digits=0) -> str:
    if not q:
        return "-"
    return f"{q['median']:,.{digits}f} [{q['q1']:,.{digits}f}-{q['q3']:,.{digits}f}]"


def interval(i, digits=0) -> str:
    if not i:
        return "-"
    return f"{i['estimate']:,.{digits}f} [{i['low']:,.{digits}f}, {i['high']:,.{digits}f}]"


def rate(x: float) -> str:
    return f"{x / 1e6:.1f} M" if x >= 1e6 else f"{x / 1e3:.0f} k"


def has_modules(python: str, modules: list[str]) -> bool:
    code = "import " + ", ".join(modules)
    return subprocess.run([python, "-c", code], capture_output=True).returncode == 0


def module_version(python: str, module: str) -> str:
    p = subprocess.run(
        [python, "-c", f"import importlib.metadata as m; print(m.version('{module}'))"],
        capture_output=True,
        text=True,
    )
    return p.stdout.strip() if p.returncode == 0 else "not installed"


def machine() -> list[str]:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or cpu
    memory = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        memory = f", {kb / 2**20:.0f} GiB of memory"
    except (OSError, ValueError, IndexError):
        pass
    version, _ = run([str(CARTPOLE), "--version"], ROOT)
    rustc = subprocess.run(["rustc", "--version"], capture_output=True, text=True).stdout.strip()
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return [
        f"- Measured {now} on {cpu}, {os.cpu_count()} cores{memory}, {platform.system()} "
        f"{platform.release()}.",
        f"- `{version.strip()}`, built by {rustc or 'an unknown rustc'}.",
    ]


def main_job(tmp: Path) -> list[str]:
    cmd = [str(CARTPOLE), "train-dqn", "--json"]
    out, wall = run(cmd, tmp)
    r = json.loads(out)
    s = r.get("solved_at")
    c = r["counters"]
    lines = ["## The main job", ""]
    HEADLINE.append([
        "the main job: CartPole, default config, seed 0",
        f"solved after {s['env_steps']:,} environment steps, {wall:.1f} s" if s else "not solved",
        shown(cmd),
    ])
    if s:
        lines.append(
            f"{shown(cmd)} (CartPole, the default config, seed 0) solved with an evaluation mean "
            f"of {s['mean']:.1f} after "
            f"{s['env_steps']:,} environment steps and {s['gradient_steps']:,} gradient steps, "
            f"{s['wall_seconds']:.2f} s into the run ({wall:.2f} s for the whole process)."
        )
    else:
        lines.append(
            f"{shown(cmd)} did not solve within {c['env_steps']:,} environment steps "
            f"({wall:.2f} s)."
        )
    return lines + [""]


def compare_headline(task: str, seeds: str, r: dict, cmd: list[str]) -> list[str]:
    cells = []
    for l in r["learners"]:
        cells.append(
            f"{l['solved']}/{l['runs']} solved, return IQM {interval(l['model_means_iqm'], 1)}"
        )
    return [f"{task}, seeds {seeds}: tabular Q-learning / DQN", " / ".join(cells), shown(cmd)]


def learners(tmp: Path) -> list[str]:
    """The report's comparison on CartPole, then the benchmark of both learners on every task."""
    lines = [
        "## Both learners on CartPole",
        "",
        "The shipped configs (`configs/qlearning.toml`, `configs/dqn.toml`) trained by `compare` on "
        "seeds the DQN config was not chosen on. A model is the Q-table at the end of its run or "
        "the DQN's `best/`; its return is its mean over 100 greedy episodes on seeds apart from "
        "training. Environment steps to solve count an unsolved run at all the steps it took. "
        "Medians with the interquartile range in brackets; IQMs with their 95% stratified "
        "bootstrap interval.",
        "",
        "| task | seeds | learner | solved | env steps to solve | env steps, IQM | model return | model return, IQM | train wall s | command |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    task, seeds = "cartpole", CARTPOLE_SEEDS
    cmd = [str(CARTPOLE), "compare", "--env", task, "--seeds", seeds, "--out", f"compare-{task}",
           "--plot", "figures/learning-curves.svg", "--json"]
    out, wall = run(cmd, tmp)
    r = json.loads(out)
    HEADLINE.append(compare_headline(task, seeds, r, cmd))
    for l in r["learners"]:
        lines.append(
            f"| {task} | {seeds} | {l['learner']} | {l['solved']}/{l['runs']} | "
            f"{iqr(l['env_steps_to_solve'])} | {interval(l['env_steps_iqm'])} | "
            f"{iqr(l['model_means'], 1)} | {interval(l['model_means_iqm'], 1)} | "
            f"{iqr(l['train_seconds'], 2)} | {shown(cmd)} ({wall:.0f} s) |"
        )
    lines += [
        "",
        "The probability that a DQN model's return beats a Q-learning model's, with its 95% "
        f"interval (the same command): {interval(r['dqn_beats_q_learning'], 2)}.",
        "",
    ]
    # "Solved" is each learner's own stopping rule; say how often it means a model that holds
    # every unseen episode to the limit.
    for l in r["learners"]:
        seeds_of = l["seeds"]
        solved = [x for x in seeds_of if x["solved"] and x.get("eval")]
        full = sum(1 for x in solved if x["eval"]["share_reaching_limit"] == 1.0)
        lines.append(
            f"- {l['learner']}: {full} of its {len(solved)} solved models last every one of the "
            "100 evaluation episodes to the step limit."
        )
    lines += [
        "",
        "Solved means the learner's own criterion: for tabular Q-learning the report's (100 "
        "training episodes in a row of at least 150 steps), for the DQN a greedy evaluation "
        "reaching 475 and then 20 greedy 10,000-step episodes held ([Glossary](glossary.md#solved)); "
        "neither promises every unseen episode.",
        "",
    ]
    return (lines + other_learners(tmp) + policy_gradients(tmp) + stays_solved(tmp)
            + keeps_the_pole_up(tmp) + reality_gap(tmp) + benchmark(tmp))


def policy_gradients(tmp: Path) -> list[str]:
    """PPO, A2C and REINFORCE with their shipped configs, each seed's first greedy evaluation
    reaching the task's threshold, on seeds none of the configs was chosen on."""
    few = PG_FEW_SEEDS
    runs = [
        ("PPO", "cartpole", "configs/ppo.toml", ["--method", "ppo", "--seeds", CARTPOLE_SEEDS]),
        ("A2C", "cartpole", "configs/a2c.toml", ["--method", "a2c", "--seeds", few]),
        ("REINFORCE", "cartpole", "configs/reinforce.toml", ["--method", "reinforce", "--seeds", few]),
        ("PPO", "acrobot", "configs/ppo-acrobot.toml", ["--env", "acrobot", "--seeds", few]),
        ("PPO", "mountain-car", "configs/ppo-mountain-car.toml", ["--env", "mountain-car", "--seeds", few]),
        ("PPO", "cartpole-physical", "configs/ppo-cartpole-physical.toml",
         ["--env", "cartpole-physical", "--seeds", few]),
        ("PPO", "mountain-car-continuous", "configs/ppo-mountain-car-continuous.toml",
         ["--env", "mountain-car-continuous", "--seeds", few]),
    ]
    lines = [
        "## Policy gradients: PPO, A2C, REINFORCE, SAC and TD3",
        "",
        "`cartpole train-pg` with its shipped configs: PPO and A2C with the RL Zoo's "
        "hyperparameters (CartPole-v1; Acrobot-v1 with observations scaled from their ranges and "
        "half the Zoo's budget; MountainCar-v0 the same, with an entropy bonus and a higher "
        "learning rate as `experiments/tuning/sweep-ppo-mountain-car.toml` chose them on seeds "
        "5000..5004; the physical cart-pole with the default PPO, untuned; MountainCarContinuous-v0 "
        "with a Gaussian policy, SB3's defaults with scaled observations, a longer discount, a larger "
        "starting deviation, an entropy bonus and a higher learning rate as "
        "`experiments/tuning/sweep-ppo-mountain-car-continuous.toml` chose them on seeds "
        "5000..5010), REINFORCE with a learned baseline as "
        "`experiments/tuning/sweep-reinforce.toml` chose it on seeds 5000..5010. Every seed stops "
        "at its first greedy 100-episode evaluation reaching the task's threshold (475, -100, -110, "
        "475 on the physical cart-pole and 90 on MountainCarContinuous) "
        "or at its budget; a seed's environment steps count all its lanes. The seeds of each "
        "command train as populations on this machine's threads, so the wall time is the "
        "whole command's.",
        "",
        "| learner | task | seeds | solved within the budget | env steps to solve | env steps, IQM (unsolved at the budget) | best evaluation, IQM | command |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    for label, task, config, args in runs:
        cmd = [str(CARTPOLE), "train-pg", *args, "--out", f"pg-{label.lower()}-{task}", "--json"]
        out, wall = run(cmd, tmp)
        r = json.loads(out)
        seeds = args[-1]
        lines.append(
            f"| {label} | {task} | {seeds} | {r['solved']}/{len(r['rows'])} (budget {r['budget']:,}) | "
            f"{iqr(r['env_steps'])} | {interval(r['env_steps_iqm'])} | {interval(r['best_eval_iqm'], 1)} | "
            f"{shown(cmd)} ({wall:.0f} s on {r['threads']} threads) |"
        )
        if label == "PPO" and task == "cartpole":
            hundred = (r, wall, cmd)
            HEADLINE.append([
                f"PPO (the RL Zoo's settings), cartpole, seeds {seeds}",
                f"{r['solved']}/{len(r['rows'])} reach 475 within {r['budget']:,} steps, median "
                f"{iqr(r['env_steps'])} steps; all {len(r['rows'])} seeds in {wall:.0f} s",
                shown(cmd),
            ])
    # The swing-up and Pendulum train their whole budgets, and each seed's final model (last/)
    # is scored on 100 episodes no evaluation during training saw.
    dqn_swingup = json.loads(run([str(CARTPOLE), "evaluate", "--model",
                                  str(ROOT / "models/dqn-cartpole-swingup-v0"), "--episodes", "100",
                                  "--json"], tmp)[0])["mean"]
    lines += [
        "",
        "The swing-up has no reward threshold and Pendulum's runs train on past it, so each seed "
        "trains its whole budget; its final model (`last/`) is then scored on 100 greedy episodes "
        "from seed 1,000,000, which no evaluation during training plays "
        "(`configs/ppo-cartpole-swingup.toml`, chosen on seeds 5000..5010 by "
        "`experiments/tuning/sweep-ppo-cartpole-swingup.toml`; "
        "`configs/ppo-cartpole-swingup-continuous.toml`, the same with a Gaussian policy on the "
        "continuous force, chosen by `experiments/tuning/sweep-ppo-cartpole-swingup-continuous.toml`; "
        "`configs/ppo-pendulum.toml`, a "
        "Gaussian policy on Pendulum's continuous torque, chosen on the same seeds by "
        "`experiments/tuning/sweep-ppo-pendulum.toml`; `configs/sac-pendulum.toml` and "
        "`configs/td3-pendulum.toml`, SAC and TD3 with the RL Zoo's Pendulum-v1 settings, untuned, "
        "their final models the ones after 20,000 steps; `configs/sac-cartpole-swingup.toml`, SAC on "
        "the swing-up's continuous force, chosen on seeds 5000..5010 by "
        "`experiments/tuning/sweep-sac-cartpole-swingup.toml`). A final model is good at 900 on the "
        "swing-up and at -200 on Pendulum, or at the level its row gives (971 for SAC on the "
        f"swing-up, above the {dqn_swingup:.1f} of the shipped discrete DQN, "
        "`models/dqn-cartpole-swingup-v0`, on the same 100 episodes).",
        "",
        "| learner | task | seeds | good final models | final model's mean return [IQR] | best evaluation, IQM | commands |",
        "|---|---|---|---:|---:|---:|---|",
    ]
    for label, task, good_at, config in [("PPO", "cartpole-swingup", 900, None),
                                         ("PPO", "cartpole-swingup", 900, "ppo-cartpole-swingup-continuous"),
                                         ("PPO", "pendulum", -200, None),
                                         ("SAC", "pendulum", -200, None),
                                         ("TD3", "pendulum", -200, None),
                                         ("SAC", "cartpole-swingup", 971, None)]:
        lines.append(final_models(tmp, label, task, few, good_at, config))
    lines.append("")
    return lines + ppo_beside_sb3(tmp, *hundred)


def final_models(tmp: Path, label: str, task: str, seeds: str, good_at: float, config: str | None = None) -> str:
    """A row of `label`'s runs on `task` over `seeds` with the task's shipped config (or the
    built-in `config`), each seed's final model scored on 100 fresh greedy episodes, good at
    `good_at` or more."""
    out_dir = f"pg-{label.lower()}-{task}" if config is None else f"pg-{config}"
    method = [] if label == "PPO" else ["--method", label.lower()]
    which = [*method, "--env", task] if config is None else ["--config", config]
    cmd = [str(CARTPOLE), "train-pg", *which, "--seeds", seeds, "--out", out_dir, "--json"]
    out, wall = run(cmd, tmp)
    r = json.loads(out)
    finals = []
    for row in r["rows"]:
        ev = [str(CARTPOLE), "evaluate", "--model", f"{out_dir}/seed-{row['seed']}/last",
              "--episodes", "100", "--json"]
        finals.append(json.loads(run(ev, tmp)[0])["mean"])
    good = sum(f >= good_at for f in finals)
    # Good at the caption's level unless the row says another.
    good_cell = f"{good}/{len(finals)}" + ("" if good_at in (900, -200) else f" (at {good_at:g} or more)")
    finals_q = {"median": statistics.median(finals), "q1": statistics.quantiles(finals, n=4)[0],
                "q3": statistics.quantiles(finals, n=4)[2]}
    continuous = config is not None or label in ("SAC", "TD3")
    shown_task = f"{task} (continuous)" if continuous and task == "cartpole-swingup" else task
    return (
        f"| {label} | {shown_task} | {seeds} | {good_cell} | {iqr(finals_q, 1)} | "
        f"{interval(r['best_eval_iqm'], 1)} | {shown(cmd)} ({wall:.0f} s on {r['threads']} threads), then "
        f"`cartpole evaluate --model {out_dir}/seed-N/last --episodes 100` |"
    )


def ppo_beside_sb3(tmp: Path, hundred: dict, hundred_wall: float, hundred_cmd: list[str]) -> list[str]:
    """Our PPO and Stable-Baselines3's with the same (the RL Zoo's) CartPole-v1 settings on the
    same seeds, one thread each, judged by the same greedy evaluation (SB3's 100 episodes stepped
    as one vector env), one after the other on this machine."""
    lines = ["### PPO beside Stable-Baselines3's PPO", ""]
    if not (PYTHON and has_modules(PYTHON, ["stable_baselines3", "gymnasium_cartpole_swingup"])):
        return lines + [
            "Not measured in this run (`--python PY` with stable-baselines3 and "
            "gymnasium-cartpole-swingup installed measures it).",
            "",
        ]
    seeds = PG_SB3_SEEDS
    ours_cmd = [str(CARTPOLE), "train-pg", "--method", "ppo", "--seeds", seeds, "--population", "1",
                "--threads", "1", "--out", "pg-ppo-alone", "--json"]
    ours = json.loads(run(ours_cmd, tmp)[0])
    sb3_cmd = [PYTHON, str(ROOT / "scripts/sb3_peers.py"), "--algo", "ppo", "--env", "cartpole",
               "--seeds", seeds, "--json"]
    peer = json.loads(run(sb3_cmd, tmp, timeout=4 * 3600)[0])
    ratios = [p["wall_seconds"] / o["wall_seconds"] for o, p in zip(ours["rows"], peer["rows"])
              if o["solved"] and p["solved"]]
    def quartiles(rows, key):
        values = [x[key] for x in rows if x["solved"]]
        if len(values) < 2:
            return {"median": values[0], "q1": values[0], "q3": values[0]}
        q = statistics.quantiles(values, n=4)
        return {"median": statistics.median(values), "q1": q[0], "q3": q[2]}

    ours_wall = quartiles(ours["rows"], "wall_seconds")["median"]
    sb3_wall = quartiles(peer["rows"], "wall_seconds")["median"]
    v = peer["versions"]
    lines += [
        f"Stable-Baselines3 {v['stable_baselines3']} (torch {v['torch']}, CPU, one thread) and "
        "`train-pg` (one seed at a time, one thread) with the RL Zoo's CartPole-v1 PPO settings "
        "(8 lanes of 32 steps, 20 epochs of minibatches of 256, gamma 0.98, GAE 0.8, learning "
        "rate and clip range linear from 1e-3 and 0.2), each seed stopping at its first greedy "
        "100-episode evaluation (every 2,560 steps, episodes from seed 1,000,000,000) reaching "
        "475; SB3's evaluations step their 100 episodes as one vector env (Gymnasium's "
        "numpy-vectorised CartPole, each episode from its seeded start). Wall time is from the "
        "start of training to the passing evaluation, evaluations included.",
        "",
        "| learner | seeds | solved | env steps to solve | wall s to solve, median | of which SB3's evaluations | command |",
        "|---|---|---:|---:|---:|---:|---|",
        f"| PPO (ours) | {seeds} | {ours['solved']}/{len(ours['rows'])} | "
        f"{iqr(quartiles(ours['rows'], 'env_steps'))} | "
        f"{ours_wall:.2f} | - | {shown(ours_cmd)} |",
        f"| Stable-Baselines3 PPO | {seeds} | {peer['solved']}/{peer['runs']} | "
        f"{iqr(quartiles(peer['rows'], 'env_steps'))} | {sb3_wall:.1f} | "
        f"{quartiles(peer['rows'], 'eval_seconds')['median']:.1f} | "
        f"{shown(sb3_cmd)} |",
        "",
        f"Per seed solved by both, SB3's wall time over ours: median {statistics.median(ratios):.1f}x "
        f"(from {min(ratios):.1f}x to {max(ratios):.1f}x over {len(ratios)} seeds). All "
        f"{len(hundred['rows'])} seeds of {shown(hundred_cmd)} above, as populations on "
        f"{hundred['threads']} threads, took {hundred_wall:.0f} s: "
        f"{hundred_wall / sb3_wall:.1f} times SB3's median wall time for one seed.",
        "",
    ]
    return lines


def stays_solved(tmp: Path) -> list[str]:
    """The DQN's solved criterion: steps and wall time to the first passing evaluation and to
    the stable model, and whether training stays solved when it goes on to its budget."""
    seeds = CARTPOLE_SEEDS
    solo = [str(CARTPOLE), "train-dqn", "--seeds", seeds, "--population", "1", "--out", "solo", "--json"]
    on = [str(CARTPOLE), "train-dqn", "--seeds", seeds, "--stop-when-solved", "false", "--out", "on", "--json"]
    r = json.loads(run(solo, tmp)[0])
    f = json.loads(run(on, tmp)[0])
    lines = [
        "## Training that stays solved",
        "",
        "A DQN run is solved by an evaluation whose mean reaches 475 only if the policy then "
        "lasts every one of 20 greedy 10,000-step episodes (`stable` in `configs/dqn.toml`); "
        f"the default config over seeds {seeds}, one training per seed so that each seed's "
        "wall time is its own. Medians with the interquartile range.",
        "",
        "| | solved | env steps | gradient steps | wall s per seed | command |",
        "|---|---:|---:|---:|---:|---|",
        f"| first evaluation at or above 475 | {r['passed']}/{len(r['rows'])} | "
        f"{iqr(r['first_pass_env_steps'])} | - | {iqr(r['first_pass_wall_seconds'], 2)} | {shown(solo)} |",
        f"| the stable model (solved) | {r['solved']}/{len(r['rows'])} | {iqr(r['env_steps'])} | "
        f"{iqr(r['gradient_steps'])} | {iqr(r['wall_seconds'], 2)} | {shown(solo)} |",
        "",
        f"Trained on to the budget of {f['budget']:,} steps after solving (Adam's rate then "
        "`learning_rate_after_solved`, and acting greedily, `exploration_after_solved`): after "
        "its first evaluation at or above 475, a median "
        f"{iqr(f['share_at_threshold'], 2)} of a seed's later evaluations stay at or above it, "
        f"and {f['last_ten']} of {f['passed']} seeds are at or above it at each of their last "
        f"10 evaluations ({shown(on)}).",
        "",
    ]
    HEADLINE.append([
        f"DQN, seeds {seeds}, trained on to the budget after solving",
        f"{f['last_ten']}/{f['passed']} seeds at or above 475 at each of their last 10 evaluations",
        shown(on),
    ])
    lines += [
        "The other tasks' DQNs trained on to their budgets (their thresholds: Acrobot -100, "
        f"MountainCar -110), seeds {OTHER_TASK_SEEDS}:",
        "",
        "| task | reached the threshold | first at or above it, env steps | later evaluations at or above it | last 10 all at or above it | command |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for task in ["acrobot", "mountain-car"]:
        cmd = [str(CARTPOLE), "train-dqn", "--env", task, "--seeds", OTHER_TASK_SEEDS,
               "--stop-when-solved", "false", "--out", f"on-{task}", "--json"]
        t = json.loads(run(cmd, tmp)[0])
        lines.append(
            f"| {task} | {t['passed']}/{len(t['rows'])} | {iqr(t['first_pass_env_steps'])} | "
            f"{iqr(t['share_at_threshold'], 2)} | {t['last_ten']}/{t['passed']} | {shown(cmd)} |"
        )
    return lines + [""]


def keeps_the_pole_up(tmp: Path) -> list[str]:
    """Every learner's held-out models on 10,000-step episodes, with and without pushes."""
    seeds = LONG_SEEDS
    lines = [
        "## Does it keep the pole up?",
        "",
        "The report's claim: the DQN, once trained, \"can maintain the pendulum in the upright "
        "position for a large amount of time\", where Q-learning keeps it up only briefly. Every "
        f"learner's models on seeds {seeds} (none of their configs was chosen on them), each "
        "evaluated over 100 greedy episodes of up to 10,000 steps from seed 1,000,000 "
        "(`--param max_episode_steps=10000`), without and with random pushes (each step with "
        "probability 0.05, 20 N either way). A model holds an episode when it lasts all 10,000 "
        "steps; medians over the models with the interquartile range, IQMs with their 95% "
        "interval.",
        "",
        "| pushes | learner | models holding every episode | share of episodes held | mean length | return IQM | P(DQN beats it) | command |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for name, extra in [("none", []), ("0.05, 20 N", ["--push-probability", "0.05", "--push-force", "20"])]:
        cmd = [str(CARTPOLE), "compare", "--env", "cartpole", "--seeds", seeds, "--with",
               "cma-es,ga,bc,dagger,ppo,lqr", "--param", "max_episode_steps=10000", "--episodes", "100",
               *extra, "--out", "long", "--overwrite", "--json"]
        r = json.loads(run(cmd, tmp)[0])
        beats = dict(r["dqn_beats_others"])
        beats["tabular Q-learning"] = r["dqn_beats_q_learning"]
        for l in r["learners"]:
            evals = [x["eval"] for x in l["seeds"] if x.get("eval")]
            held = [e["share_reaching_limit"] for e in evals]
            lengths = [e["mean_length"] for e in evals]
            whole = sum(1 for h in held if h == 1.0)
            p = "-" if l["learner"] == "DQN" else interval(beats.get(l["learner"]), 2)
            lines.append(
                f"| {name} | {l['learner']} | {whole}/{len(held)} | "
                f"{statistics.median(held):.2f} | {statistics.median(lengths):,.0f} | "
                f"{interval(l['model_means_iqm'], 0)} | {p} | {shown(cmd)} |"
            )
        if name == "none":
            dqn = next(l for l in r["learners"] if l["learner"] == "DQN")
            HEADLINE.append([
                f"CartPole, seeds {seeds}: DQN models on 10,000-step episodes",
                f"{sum(1 for x in dqn['seeds'] if x.get('eval') and x['eval']['share_reaching_limit'] == 1.0)}"
                f"/{len(dqn['seeds'])} hold every one of 100; P(DQN beats Q-learning) "
                f"{interval(r['dqn_beats_q_learning'], 2)}",
                shown(cmd),
            ])
    return lines + [""]


def other_learners(tmp: Path) -> list[str]:
    """Every learner and the LQR controller on CartPole, on seeds none of their configs saw."""
    task, seeds = "cartpole", OTHERS_SEEDS
    cmd = [str(CARTPOLE), "compare", "--env", task, "--seeds", seeds, "--with", "cma-es,ga,bc,dagger,ppo,lqr",
           "--out", "compare-all", "--json"]
    out, wall = run(cmd, tmp)
    r = json.loads(out)
    lines = [
        "## Every learner and the LQR controller on CartPole",
        "",
        "The report's future work: a genetic algorithm (`configs/ga.toml`), CMA-ES "
        "(`configs/cmaes.toml`), behaviour cloning and DAgger from the shipped LQR controller "
        "(`configs/bc.toml`, `configs/dagger.toml`) and PPO (`configs/ppo.toml`), beside the "
        "report's two learners and the controller, "
        f"on seeds {seeds}, which none of their configs was chosen on. For BC and DAgger the "
        "environment steps are the expert's labels. A model's return is its mean over 100 greedy "
        "episodes from seed 1,000,000.",
        "",
        "| learner | solved | env steps (labels) to solve | env steps, IQM | model return | model return, IQM | train wall s | command |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for l in r["learners"]:
        lines.append(
            f"| {l['learner']} | {l['solved']}/{l['runs']} | {iqr(l['env_steps_to_solve'])} | "
            f"{interval(l['env_steps_iqm'])} | {iqr(l['model_means'], 1)} | "
            f"{interval(l['model_means_iqm'], 1)} | {iqr(l['train_seconds'], 2)} | "
            f"{shown(cmd)} ({wall:.0f} s) |"
        )
    lines += ["", "The probability that a DQN model's return beats each other's, with its 95% interval "
              "(the same command): "
              + "; ".join(f"{label} {interval(p, 2)}" for label, p in r["dqn_beats_others"]) + ".", ""]
    by = {l["learner"]: l for l in r["learners"]}
    HEADLINE.append([
        f"{task}, seeds {seeds}: CMA-ES / GA / DAgger (labels) / LQR",
        " / ".join(f"{by[k]['solved']}/{by[k]['runs']} solved, return IQM {interval(by[k]['model_means_iqm'], 1)}"
                   for k in ["CMA-ES", "GA", "DAgger", "LQR (controller)"]),
        shown(cmd),
    ])
    return lines


def reality_gap(tmp: Path) -> list[str]:
    """`cartpole reality-gap`: CartPole models on the physical cart-pole, fine-tuned there, beside
    domain randomisation, training there from scratch and LQR; its two figures."""
    seeds = GAP_SEEDS
    cmd = [str(CARTPOLE), "reality-gap", "--seeds", seeds, "--out", "reality-gap",
           "--plot", "figures/reality-gap.svg", "--curves", "figures/reality-gap-curves.svg", "--json"]
    out, wall = run(cmd, tmp)
    r = json.loads(out)
    lines = [
        "## The reality gap: CartPole to the physical cart-pole",
        "",
        f"`cartpole reality-gap` on seeds {seeds} ({wall:.0f} s): every model's mean return over "
        f"{r['episodes']} greedy episodes from seed {r['eval_seed']} on CartPole (the simulation) and "
        "on `cartpole-physical` (Florian's equations with friction, a DC motor, a step of delay and "
        f"encoders, on Quanser IP02 parameters); fine-tuning and training from scratch get {r['finetune_steps']} "
        "environment steps on the physical model. IQMs with their 95% stratified bootstrap intervals.",
        "",
        "| arm | models | simulation return, IQM | physical return, IQM | physical episodes lasting 500 steps | physical steps to solve there | solved there |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for a in r["arms"]:
        steps = a["physical_steps"]
        solved = f"{a['physical_solved']}/{len(steps)}" if steps else "-"
        median = f"{statistics.median(steps):,.0f}" if steps else "-"
        lines.append(
            f"| {a['arm']} | {a['models']} | {interval(a['simulation_iqm'], 1)} | {interval(a['physical_iqm'], 1)} | "
            f"{100 * a['physical_success']:.1f}% | {median} | {solved} |"
        )
    lines += [
        "",
        "The probability that a fine-tuned model beats a plain one on the physical model: "
        f"{interval(r['finetuned_beats_plain'], 2)}; a randomised one: {interval(r['randomized_beats_plain'], 2)} "
        f"({shown(cmd)}).",
        "",
    ]
    plain = next(a for a in r["arms"] if a["arm"] == "plain")
    tuned = next(a for a in r["arms"] if a["arm"] == "fine-tuned")
    HEADLINE.append([
        f"reality gap, seeds {seeds}: plain DQN on the simulation / on the physical cart-pole / fine-tuned there",
        f"return IQM {interval(plain['simulation_iqm'], 1)} / {interval(plain['physical_iqm'], 1)} / "
        f"{interval(tuned['physical_iqm'], 1)}",
        shown(cmd),
    ])
    return lines


def benchmark(tmp: Path) -> list[str]:
    """`cartpole benchmark`: every learner, every task, its default seeds; its plots."""
    (tmp / "benchmark-figures").mkdir()
    cmd = [str(CARTPOLE), "benchmark", "--results", "benchmark", "--plots", "benchmark-figures",
           "--param", "max_episode_steps=10000"]
    if QUICK:
        cmd += ["--tasks", "cartpole,acrobot", "--seeds", "20000..20003"]
    out, wall = run(cmd, tmp)
    # Every run is recorded in the results folder now, so this reports without training.
    json_out, _ = run(cmd + ["--json", "--overwrite"], tmp)
    r = json.loads(json_out)
    for f in (tmp / "benchmark-figures").iterdir():
        shutil.copyfile(f, tmp / "figures" / f"benchmark-{f.name}")
    n = r["seeds"]["end"] - r["seeds"]["start"]
    by = {l: dict((x["name"], i) for x, i in agg) for l, agg in r["aggregates"]}
    cells = [f"{l}: IQM {interval(a['iqm'], 2)}" for l, a in by.items()]
    versus = [f"P({i['x']} > {i['y']}) {interval(i['overall'], 2)}" for i in r["improvements"]]
    HEADLINE.append([
        f"the benchmark: {', '.join(by)}; {len(r['normalisation'])} tasks, {n} seeds each, normalised scores",
        "; ".join(cells + versus) + f"; {wall:.0f} s",
        shown(cmd),
    ])
    body = out.split("\n", 2)[2] if out.startswith("###") else out
    return [
        "## The benchmark",
        "",
        f"{shown(cmd)} ({wall:.0f} s; [what it measures](experiments.md#benchmark-every-learner-over-the-task-family)):",
        "",
        body.rstrip("\n"),
        "",
        "![the benchmark's interval estimates and performance profiles](figures/benchmark-aggregates.svg)",
        "",
        "![the DQN's and PPO's sample-efficiency curves](figures/benchmark-sample-efficiency.svg)",
        "",
        "The same plots as PNG: [aggregates](figures/benchmark-aggregates.png), "
        "[sample efficiency](figures/benchmark-sample-efficiency.png).",
        "",
    ]


def populations(tmp: Path) -> list[str]:
    together = [str(CARTPOLE), "train-dqn", "--seeds", POPULATION_SEEDS, "--out", "together", "--json"]
    apart = together[:-3] + ["--population", "1", "--out", "apart", "--json"]
    out_t, wall_t = run(together, tmp)
    out_a, wall_a = run(apart, tmp)
    t, a = json.loads(out_t), json.loads(out_a)
    same = [(row["seed"], row["env_steps"]) for row in t["rows"]] == [
        (row["seed"], row["env_steps"]) for row in a["rows"]
    ]
    lines = [
        "## Populations",
        "",
        f"The default config over seeds {POPULATION_SEEDS}, trained as populations (one per "
        "thread, every seed of a population in one stacked network) and one training per seed, "
        "on every core either way.",
        "",
        "| how | solved | env steps to solve | wall s, all seeds | peak memory | command |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for name, r, wall, cmd in [("populations", t, wall_t, together), ("one per seed", a, wall_a, apart)]:
        mem = r.get("peak_memory_bytes")
        lines.append(
            f"| {name} | {r['solved']}/{len(r['rows'])} | {iqr(r['env_steps'])} | {wall:.1f} | "
            f"{(mem or 0) / 2**20:.0f} MB | {shown(cmd)} |"
        )
    HEADLINE.append([
        f"DQN over seeds {POPULATION_SEEDS}: populations against one training per seed",
        f"{t['solved']}/{len(t['rows'])} solved; {wall_t:.1f} s against {wall_a:.1f} s (x{wall_a / wall_t:.1f})",
        shown(together),
    ])
    lines += [
        "",
        f"Populations take {wall_t / wall_a:.2f} times the wall seconds of one training per "
        f"seed (x{wall_a / wall_t:.1f} faster); the seeds' results are "
        + ("identical, seed by seed." if same else "**not** identical (a bug: report it).")
        + " Wall seconds are the processes', start-up, evaluations and checkpoints included.",
        "",
    ]
    return lines


def environments(tmp: Path) -> list[str]:
    cmd = [str(CARTPOLE), "bench", "env", "--json"]
    out, _ = run(cmd, tmp)
    r = json.loads(out)
    refs = {}
    ref_cmd = None
    if PYTHON and has_modules(PYTHON, ["gymnasium", "gymnasium_cartpole_swingup"]):
        ref_cmd = [PYTHON, str(ROOT / "scripts/reference_step_rates.py"), "--json"]
        ref_out, _ = run(ref_cmd, tmp)
        refs = json.loads(ref_out)
    lines = [
        "## The environments",
        "",
        f"Steps per second, random actions: one environment on one core, and a batch of lanes "
        f"on every core ({shown(cmd)})"
        + (f"; the reference implementation through `gymnasium.make` ({shown(ref_cmd)})." if ref_cmd else
           "; the references were not measured (no Python with gymnasium and "
           "gymnasium-cartpole-swingup was given: `--python PY`)."),
        "",
        "| task | single | batched | reference, single | single / reference |",
        "|---|---:|---:|---:|---:|",
    ]
    for t in r["rows"]:
        ref = refs.get(t["env"])
        single = t["single"]["steps_per_sec"]
        if t["env"] == "cartpole":
            HEADLINE.append([
                "CartPole steps per second: one env on one core; batched on every core",
                f"{rate(single)}; {rate(t['batched']['steps_per_sec'])}"
                + (f" (Gymnasium's single env: {rate(ref)})" if ref else ""),
                shown(cmd),
            ])
        lines.append(
            f"| {t['env']} | {rate(single)} | {rate(t['batched']['steps_per_sec'])} | "
            + (f"{rate(ref)} | {single / ref:.0f}x |" if ref else "- | - |")
        )
    return lines + [""]


def phases(tmp: Path) -> list[str]:
    cmd = [str(CARTPOLE), "bench", "phases"] + (["--sizes", "1,2"] if QUICK else [])
    out, _ = run(cmd, tmp)
    return [
        "## Where DQN training's time goes",
        "",
        f"One population of each size with the default config on one thread ({shown(cmd)}):",
        "",
        out.strip(),
        "",
    ]


def figures(tmp: Path) -> list[str]:
    """Draws the figures the book shows that no other part drew."""
    made = []
    commands = [
        ["plot-policy", "--model", "models/q-table.json", "--out", "figures/policy-q-table.svg"],
        ["plot-policy", "--model", "models/dqn-cartpole-v1", "--out", "figures/policy-dqn.svg"],
        ["evaluate", "--model", "models/dqn-cartpole-v1", "--episodes", "1", "--animate",
         "figures/episode.gif", "--push-probability", "0.05", "--push-force", "20", "--frame-every", "3"],
        ["evaluate", "--model", "models/dqn-cartpole-swingup-v0", "--episodes", "1", "--animate",
         "figures/swingup.gif", "--frame-every", "4"],
        ["plot-run", "together", "--out", "figures/run-seeds.png",
         "--title", f"cartpole: configs/dqn.toml, seeds {POPULATION_SEEDS}"],
    ]
    for vary, levels in [("push-force", "0,10,20,30,40"), ("obs-noise-scale", "0,0.05,0.1,0.2,0.4"),
                         ("length", "0.25,0.5,0.75,1,2")]:
        commands.append(["robustness", "--model", "models/q-table.json", "--model", "models/dqn-cartpole-v1",
                         "--label", "tabular", "--label", "dqn", "--vary", vary, "--levels", levels,
                         "--plot", f"figures/robustness-{vary.replace('-scale', '')}.svg"])
    for c in commands:
        cmd = [str(CARTPOLE)] + c
        run(cmd, tmp)
        made.append(f"- {shown(cmd)}")
    # The web app's screenshots need headless Chromium (Debian's chromium package).
    if shutil.which("chromium"):
        cmd = [sys.executable, str(ROOT / "scripts/serve_screenshots.py"), "--cartpole", str(CARTPOLE),
               "--out", "figures"]
        run(cmd, tmp)
        made.append(f"- {shown(cmd)}")
    else:
        made.append("- not drawn in this run: `serve-play.png` and `serve-train.png` (no chromium)")
    return [
        "## Figures",
        "",
        "The book's figures, drawn by the commands above (learning curves, `run-seeds.png`) and these:",
        "",
    ] + made + [""]


def python_package(tmp: Path) -> list[str]:
    lines = ["## The Python package", ""]
    if not (PYTHON and has_modules(PYTHON, ["gymnasium", "cartpole_rl"])):
        return lines + [
            "Not measured: give `--python PY` with an interpreter that has the package "
            "(`pip install ./python[test]`).",
            "",
        ]
    cmd = [PYTHON, str(ROOT / "scripts/python_bench.py"), "--json"]
    out, _ = run(cmd, tmp)
    r = json.loads(out)
    single, vector = r["single_step_us"], r["vector_steps_per_s"]
    lines += [
        f"CartPole-v1 with random actions, Gymnasium {r['gymnasium']} in the same interpreter, "
        f"the median of three alternating measurements of 2 s each ({shown(cmd)}):",
        "",
        "| measured | Gymnasium | cartpole_rl | cartpole_rl, copy=False | cartpole_rl / Gymnasium |",
        "|---|---:|---:|---:|---:|",
        f"| one env's `step` through `gymnasium.make` | {single['gymnasium']:.2f} us | "
        f"{single['ours']:.2f} us | - | {single['gymnasium'] / single['ours']:.1f}x faster |",
    ]
    for n in (256, 4096):
        g, o, nc = vector[f"gymnasium x {n}"], vector[f"ours x {n}"], vector[f"ours, copy=False x {n}"]
        lines.append(
            f"| vector env, {n:,} lanes, steps/s | {rate(g)} | {rate(o)} | {rate(nc)} | {o / g:.1f}x |"
        )
    p = r["pickle_us"]
    for how, what in (
        ("", "ten steps into an episode, through `gymnasium.make`"),
        (", unwrapped", "ten steps into an episode, unwrapped"),
        (", after the first step", "after an episode's first step, through `gymnasium.make`"),
    ):
        g, o = p["gymnasium" + how], p["ours" + how]
        lines.append(
            f"| `pickle.loads(pickle.dumps(env))` {what} | {g:.0f} us | {o:.0f} us | - | "
            f"{g / o:.1f}x faster |"
        )
    lines += [
        "",
        "After an episode's first step Gymnasium's `PassiveEnvChecker` still holds the reset's "
        "observation (it keeps it until the second step, to check that the env does not reuse its "
        "arrays), so a pickle then carries a NumPy array as well.",
    ]
    return lines + [""] + python_training(tmp)


def python_training(tmp: Path) -> list[str]:
    """`train_dqn` from Python beside `train-dqn --seeds` on the same 100 seeds, alternating."""
    n = 8 if QUICK else 100
    code = (
        f"import cartpole_rl, sys; cartpole_rl.train_dqn(seeds=range({n}), out=sys.argv[1], "
        "overwrite=True, progress=False)"
    )
    py = [PYTHON, "-c", code, "py"]
    cli = [str(CARTPOLE), "train-dqn", "--seeds", f"0..{n}", "--out", "cli", "--overwrite"]
    walls: dict[str, list[float]] = {"py": [], "cli": []}
    for _ in range(3):
        for name, cmd in (("py", py), ("cli", cli)):
            walls[name].append(run(cmd, tmp)[1])
    ratios = sorted(p / c for p, c in zip(walls["py"], walls["cli"]))
    med = statistics.median
    return [
        f"Training from Python: `cartpole_rl.train_dqn(seeds=range({n}))` beside `cartpole "
        f"train-dqn --seeds 0..{n}`, the default config, three alternating runs of each, whole "
        f"processes: Python {med(walls['py']):.1f} s, the command line {med(walls['cli']):.1f} s "
        f"(medians), the median of the pairs' ratios {ratios[1]:.2f}.",
        "",
    ]


def sb3(tmp: Path) -> list[str]:
    lines = ["## Stable-Baselines3 on the same seeds", ""]
    if not (PYTHON and has_modules(PYTHON, ["stable_baselines3", "gymnasium_cartpole_swingup"])):
        return lines + [
            "Not measured in this run (`--python PY --sb3` with stable-baselines3 and "
            "gymnasium-cartpole-swingup installed measures it; hours on a CPU).",
            "",
        ]
    lines += [
        f"Stable-Baselines3 {module_version(PYTHON, 'stable-baselines3')} (torch "
        f"{module_version(PYTHON, 'torch')}, CPU) with the RL Zoo's tuned DQN settings, evaluated "
        "as ours are, on the benchmark's seeds; compare with its DQN rows above.",
        "",
        "| task | seeds | solved | env steps to solve (solved seeds) | best evaluation | wall s per seed | command |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for task in ["acrobot", "mountain-car", "cartpole-swingup"]:
        seeds = BENCHMARK_SEEDS
        cmd = [PYTHON, str(ROOT / "scripts/sb3_peers.py"), "--env", task, "--seeds", seeds, "--json"]
        out, _ = run(cmd, tmp, timeout=6 * 3600)
        r = json.loads(out)
        rows = r["rows"]
        solved = [x for x in rows if x.get("solved")]
        best = statistics.median(x["best_mean"] for x in rows)
        steps = statistics.median(x["env_steps"] for x in solved) if solved else None
        wall = statistics.median(x["wall_seconds"] for x in rows)
        lines.append(
            f"| {task} | {seeds} | {len(solved)}/{len(rows)} | "
            f"{'-' if steps is None else f'{steps:,.0f}'} | {best:.1f} | {wall:.0f} | {shown(cmd)} |"
        )
    return lines + [""]


def main() -> None:
    global CARTPOLE, PYTHON, QUICK, CARTPOLE_SEEDS, POPULATION_SEEDS, OTHERS_SEEDS, GAP_SEEDS, PG_FEW_SEEDS
    global PG_SB3_SEEDS
    global LONG_SEEDS, OTHER_TASK_SEEDS
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--python", help="an interpreter with gymnasium (and cartpole_rl, stable-baselines3)")
    p.add_argument("--sb3", action="store_true", help="also train Stable-Baselines3's DQN (hours)")
    p.add_argument("--out", default=str(ROOT / "docs/results.md"))
    p.add_argument("--quick", action="store_true",
                   help="a smoke test of the script in a minute or two: few seeds, two tasks; its page is not for publishing")
    a = p.parse_args()
    QUICK = a.quick
    if QUICK:
        CARTPOLE_SEEDS = "1000..1003"
        POPULATION_SEEDS = "1000..1004"
        OTHERS_SEEDS = "3000..3003"
        PG_FEW_SEEDS = "1000..1002"
        PG_SB3_SEEDS = "1000..1002"
        GAP_SEEDS = "0..3"
        LONG_SEEDS = "3000..3003"
        OTHER_TASK_SEEDS = "1000..1002"
    CARTPOLE = Path(os.environ.get("CARTPOLE", ROOT / "target/release/cartpole")).resolve()
    if not CARTPOLE.is_file():
        sys.exit(f"no binary at {CARTPOLE}: run `cargo build --release` or set CARTPOLE")
    PYTHON = a.python and str(Path(a.python).absolute())
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cartpole-results-") as d:
        tmp = Path(d)
        facts = machine()
        machine_line = facts[0].removeprefix("- Measured ").split(" on ", 1)[1]
        machine_line = "On " + machine_line.rstrip(".") + ":"
        body = facts + [""]
        (tmp / "figures").mkdir()
        for part in [main_job, learners, populations, phases, environments, python_package, figures]:
            body += part(tmp)
        if a.sb3:
            body += sb3(tmp)
        took = time.perf_counter() - started
        for f in (tmp / "figures").iterdir():
            shutil.copyfile(f, ROOT / "docs/figures" / f.name)
    page = [
        "# Results",
        "",
    ] + (["**A quick smoke run of the script (`--quick`): few seeds; not for publishing.**", ""] if QUICK else []) + [
        "Every figure on this page was printed by the command beside it, on the machine below, "
        "in one run of `python3 scripts/results.py` "
        f"({took / 60:.0f} minutes; it rewrites this page). Wall times are this machine's: "
        "measure again before comparing with another.",
        "",
    ] + body
    out = Path(a.out)
    tmp_out = out.with_suffix(".md.tmp")
    tmp_out.write_text("\n".join(page).rstrip("\n") + "\n")
    os.replace(tmp_out, out)
    write_headline(machine_line)
    print(f"wrote {out}, README.md's headline table and docs/figures/ in {took:.0f} s", file=sys.stderr)


def write_headline(machine_line: str) -> None:
    """Rewrites the README's table of headline results, between its two markers."""
    readme = ROOT / "README.md"
    text = readme.read_text()
    start, end = "<!-- results:start -->", "<!-- results:end -->"
    if start not in text or end not in text:
        sys.exit(f"README.md has no {start} ... {end} section to rewrite")
    rows = ["| result | figure | command |", "|---|---|---|"]
    rows += [f"| {a} | {b} | {c} |" for a, b, c in HEADLINE]
    table = "\n".join([start, "", machine_line, "", *rows, "", end])
    before, rest = text.split(start, 1)
    after = rest.split(end, 1)[1]
    tmp = readme.with_suffix(".md.tmp")
    tmp.write_text(before + table + after)
    os.replace(tmp, readme)


CARTPOLE: Path
PYTHON: str | None
HEADLINE: list[list[str]] = []
QUICK = False

if __name__ == "__main__":
    main()
