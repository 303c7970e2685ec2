#!/usr/bin/env python3
"""Makes every trained model under models/ again with the command its record gives, and says
whether each matches the shipped one.

The commands are read from models/README.md: each model's section (a heading naming it in
backticks) holds one ```sh block with the `cartpole` command that made it, writing under
`runs/models/`. Each runs in a fresh temporary folder with the binary given (by default the
release build, target/release/cartpole). A network model (a DQN's or a PPO's) is its run's `best/`: it matches when its
weight file is the same byte for byte and its checkpoint.json the same but for the wall time
it records. A Q-table matches when its file is the same but for its wall time. The classical
controllers are not trained, so there is nothing to make again.

    python3 scripts/rebuild_models.py              # rebuild and compare every model
    python3 scripts/rebuild_models.py --only q-table.json
    python3 scripts/rebuild_models.py --ship       # and copy each rebuilt model into models/

`--ship` is for when the arithmetic changes on purpose: the models and their records change
together (then update src/store/shipped.rs's list and the figures the tests and docs pin).
Exit status 0 when every model rebuilt matches (or was shipped), 1 otherwise.
"""

import argparse
import json
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"


def commands():
    """(model name, command words) for every model section of models/README.md with a command."""
    text = (MODELS / "README.md").read_text()
    found = []
    for section in re.split(r"^## ", text, flags=re.M)[1:]:
        name = re.match(r"`([^`]+?)/?`", section)
        block = re.search(r"```sh\n(.*?)```", section, flags=re.S)
        if name and block:
            lines = [l for l in block.group(1).splitlines() if l.startswith("cartpole ")]
            if len(lines) != 1:
                sys.exit(f"models/README.md: the section of {name.group(1)} has {len(lines)} commands; give one")
            found.append((name.group(1), shlex.split(lines[0])))
    return found


def without_wall_time(value):
    """The JSON value with every `wall_seconds` taken out."""
    if isinstance(value, dict):
        return {k: without_wall_time(v) for k, v in value.items() if k != "wall_seconds"}
    if isinstance(value, list):
        return [without_wall_time(v) for v in value]
    return value


def same_json(a: Path, b: Path):
    return without_wall_time(json.loads(a.read_text())) == without_wall_time(json.loads(b.read_text()))


def compare(shipped: Path, made: Path):
    """None when `made` matches `shipped`, else what differs."""
    if shipped.is_file():
        return None if same_json(shipped, made) else "the file differs (beyond its wall time)"
    names = sorted(p.name for p in shipped.iterdir() if p.name != "README.md")
    made_names = sorted(p.name for p in made.iterdir())
    if names != made_names:
        return f"files {made_names}, not {names}"
    for name in names:
        if name.endswith(".json"):
            if not same_json(shipped / name, made / name):
                return f"{name} differs (beyond its wall time)"
        elif (shipped / name).read_bytes() != (made / name).read_bytes():
            return f"{name} differs byte for byte"
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin", default=str(ROOT / "target" / "release" / "cartpole"),
                        help="the cartpole binary (default: the release build)")
    parser.add_argument("--only", action="append", help="rebuild only this model (repeatable)")
    parser.add_argument("--ship", action="store_true", help="copy each rebuilt model into models/")
    args = parser.parse_args()
    if not Path(args.bin).is_file() and shutil.which(args.bin) is None:
        sys.exit(f"no binary '{args.bin}': build it (cargo build --release) or give --bin")
    recorded = commands()
    names = [n for n, _ in recorded]
    todo = recorded
    if args.only:
        unknown = set(args.only) - set(names)
        if unknown:
            sys.exit(f"no model {sorted(unknown)} in models/README.md; it has {names}")
        todo = [(n, c) for n, c in recorded if n in args.only]
    failed = 0
    for name, words in todo:
        if words[0] != "cartpole" or "--out" not in words:
            sys.exit(f"models/README.md: {name}'s command must be `cartpole ... --out runs/models/...`")
        out = words[words.index("--out") + 1]
        with tempfile.TemporaryDirectory(prefix="rebuild-") as work:
            (Path(work) / out).parent.mkdir(parents=True, exist_ok=True)
            run = subprocess.run([args.bin, *words[1:]], cwd=work, capture_output=True, text=True)
            if run.returncode != 0:
                print(f"{name}: the command failed: {' '.join(words)}\n{run.stderr}")
                failed += 1
                continue
            made = Path(work) / out
            if made.is_dir():
                made = made / "best"
            shipped = MODELS / name
            if args.ship:
                if made.is_dir():
                    keep = shipped / "README.md"
                    note = keep.read_text() if keep.is_file() else None
                    shutil.rmtree(shipped)
                    shutil.copytree(made, shipped)
                    if note is not None:
                        keep.write_text(note)
                else:
                    shutil.copyfile(made, shipped)
                print(f"{name}: shipped the rebuilt model ({' '.join(words)})")
                continue
            differs = compare(shipped, made)
            if differs:
                failed += 1
                print(f"{name}: DIFFERS: {differs} ({' '.join(words)})")
            else:
                print(f"{name}: matches ({' '.join(words)})")
    for controller in [] if args.only else sorted(MODELS.glob("*.json")):
        if controller.name not in names:
            print(f"{controller.name}: a classical controller, not trained; nothing to rebuild")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
