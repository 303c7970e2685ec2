"""Screenshots of `cartpole serve` for the book: the play view (CartPole with its shipped model)
and the train view (a CartPole DQN trained from the app, its curve), taken by headless
Chromium (Debian's `chromium` package).

    python3 scripts/serve_screenshots.py --cartpole target/release/cartpole --out docs/figures

Starts the server on a free loopback port in a temporary folder, starts the run through the
app's own API, waits for it to finish, and writes serve-play.png and serve-train.png.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def shoot(browser: str, url: str, out: Path) -> None:
    subprocess.run(
        [browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--window-size=1300,1150", "--virtual-time-budget=3000", f"--screenshot={out}", url],
        check=True, capture_output=True, timeout=120,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cartpole", required=True, help="the cartpole binary")
    p.add_argument("--out", required=True, help="the folder the screenshots go to")
    a = p.parse_args()
    browser = chromium()
    if browser is None:
        sys.exit("no chromium: install Debian's chromium package (apt-get install chromium)")
    out = Path(a.out).resolve()
    with tempfile.TemporaryDirectory(prefix="cartpole-serve-") as d:
        server = subprocess.Popen(
            [str(Path(a.cartpole).resolve()), "serve", "--bind", "127.0.0.1:0"],
            cwd=d, stdout=subprocess.PIPE, text=True,
        )
        try:
            line = server.stdout.readline()
            base = line.split("serving on ", 1)[1].split(" ", 1)[0].rstrip("/")
            shoot(browser, f"{base}/#task=cartpole&model=dqn-cartpole-v1&seed=0", out / "serve-play.png")
            request = urllib.request.Request(
                f"{base}/api/runs", data=json.dumps({"task": "cartpole", "learner": "dqn"}).encode(),
                headers={"content-type": "application/json"},
            )
            run = json.load(urllib.request.urlopen(request))["id"]
            while json.load(urllib.request.urlopen(f"{base}/api/runs/{run}"))["run"]["status"] == "training":
                time.sleep(0.2)
            shoot(browser, f"{base}/#task=cartpole&model=run:{run}&run={run}", out / "serve-train.png")
        finally:
            server.terminate()
            server.wait(timeout=30)
    print(f"wrote {out / 'serve-play.png'} and {out / 'serve-train.png'}")


if __name__ == "__main__":
    main()
