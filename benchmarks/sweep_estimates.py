"""What each sweep file under experiments/ would cost on this machine, as the estimator says.

Runs `safex submit FILE --dry-run --fit` for every runnable sweep file (a file with a
``name``; the ``base`` includes are not sweeps), and again with ``--probe`` where the
built-in figures have none for the file's envs (the CPO tasks, exploration and option
envs). Nothing is trained and Ray is not started. The probe cache goes to a fresh temporary
directory, so every probe of a run is measured in that run, under that minute's load
(recorded as ``load1``); the built-in pass reads another, empty one (a cached probe would
otherwise replace the built-in figures). Writes one CSV row per file: trials, env steps,
the figures used, wall clock and core-hours, or the estimator's refusal.
`benchmarks/RESULTS.md` quotes it.

    python benchmarks/sweep_estimates.py --out benchmarks/results/sweep_estimates_DATE.csv
"""

from __future__ import annotations

import argparse
import csv
import datetime
import os
import pathlib
import re
import subprocess
import sys
import tempfile

import yaml

REPO = pathlib.Path(__file__).resolve().parents[1]
SAFEX = pathlib.Path(sys.executable).with_name("safex")
LINE = re.compile(r"this machine \(.*?\): (?P<what>.*)$", re.M)
TIME = re.compile(r"(?P<wall>[\d.,]+ (?:s|min|h|days)) wall clock, (?P<core>[\d.,]+) core-hours")


def sweep_files() -> list[pathlib.Path]:
    """Every YAML under experiments/ that names a sweep (includes have no ``name``)."""
    files = sorted((REPO / "experiments").rglob("*.yaml"))
    return [f for f in files if "name" in (yaml.safe_load(f.read_text()) or {})]


def estimate(path: pathlib.Path, probe: bool, cache: str) -> dict[str, str]:
    cmd = [str(SAFEX), "submit", str(path.relative_to(REPO)), "--dry-run", "--fit"]
    cmd += ["--probe"] if probe else []
    run = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900,
                         env={**os.environ, "SAFEX_CACHE": cache})
    text = run.stdout + run.stderr
    trials = re.search(r"^trials: (\d+)", text, re.M)
    steps = re.search(r"^total env steps: ([\d,]+)", text, re.M)
    line = LINE.search(text)
    source = re.search(r"^estimate from (.*?)(?: \(|$)", text, re.M)
    times = TIME.search(line.group("what")) if line else None
    error = "" if run.returncode == 0 else text.strip().splitlines()[-1][:300]
    return {"command": " ".join(["safex", *cmd[1:]]),
            "trials": trials.group(1) if trials else "",
            "env_steps": steps.group(1).replace(",", "") if steps else "",
            "figures": source.group(1) if source else "",
            "wall_clock": times.group("wall") if times else "",
            "core_hours": times.group("core").replace(",", "") if times else "",
            "estimate": line.group("what") if line else "", "error": error}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=pathlib.Path, required=True)
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO,
                            capture_output=True, text=True).stdout.strip()
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    rows = []
    with tempfile.TemporaryDirectory() as empty, tempfile.TemporaryDirectory() as cache:
        for path in sweep_files():
            row = estimate(path, probe=False, cache=empty)
            if not row["wall_clock"]:  # no built-in figure for these envs: measure here
                row = estimate(path, probe=True, cache=cache)
            row = {"file": str(path.relative_to(REPO)), **row, "commit": commit, "date": date,
                   "load1": f"{os.getloadavg()[0]:.2f}"}
            rows.append(row)
            print(f"{row['file']}: {row['estimate'] or row['error']}", flush=True)
    with args.out.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
