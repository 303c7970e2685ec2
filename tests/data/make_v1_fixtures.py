"""Writes tests/data/v1/: a DQN run folder and a Q-table file in the oldest layouts of format
version 1, which the readers upgrade (src/store/upgrade.rs) and tests/old_layouts.rs loads.

Input: files written by a build that still wrote a CartPole training state's environment as a
bare episode under `env` (commit 8609f51):

    cartpole train-dqn --seed 5 --total-timesteps 1000 --out RUN
    cartpole train-q --seed 3 --out Q.json

This script copies them and takes out what later builds added, so that they read as files written
when CartPole was the only task: no `task` key in any `env` table, `solved_length` for
`solved_return`, no `episode_returns` in a Q-table's result, and no `episodes` or
`share_succeeded` in an evaluation record. Usage: make_v1_fixtures.py RUN Q.json
"""
import json
import re
import shutil
import sys
from pathlib import Path

OUT = Path(__file__).parent / "v1"


def old_env(config):
    config["env"].pop("task")


def old_record(record):
    if record:
        record.pop("episodes", None)
        record.pop("share_succeeded", None)


def dump(value, path):
    path.write_text(json.dumps(value, indent=2) + "\n")


def main(run, q_table):
    shutil.rmtree(OUT, ignore_errors=True)
    shutil.copytree(run, OUT / "run")
    (OUT / "run" / "metrics.jsonl").unlink()
    for role in ["best", "last"]:
        path = OUT / "run" / role / "checkpoint.json"
        meta = json.loads(path.read_text())
        old_env(meta["config"])
        old_record(meta["evaluation"])
        dump(meta, path)
    # progress.json keeps its generators' 128-bit states as written: edit its text, not a parse.
    for path in (OUT / "run" / "last").glob("state-*/progress.json"):
        text = path.read_text()
        for key in ['"episodes":', '"share_succeeded":']:
            assert key in text
        text = re.sub(r',"episodes":\d+(?=,"gradient_steps")', "", text)
        text = re.sub(r',"share_succeeded":[^,}]+', "", text)
        path.write_text(text)
    q = json.loads(Path(q_table).read_text())
    old_env(q["config"])
    q["config"]["solved_length"] = q["config"].pop("solved_return")
    q["result"].pop("episode_returns")
    dump(q, OUT / "q-table.json")


if __name__ == "__main__":
    main(*sys.argv[1:])
