"""safex against Safety-Gymnasium 1.0.0, measured in pairs on the same machine.

The throughput targets of the environments issue are absolute steps/s "on the development
machine", set beside Safety-Gymnasium's figures measured there (e.g. PointGoal1 523 steps/s,
its model's physics ceiling 7,630). The machine is a shared VM whose speed moves by tens of
percent from day to day, so an absolute figure alone cannot say whether a target is met.
This script re-measures the reference itself, alternating with safex, and prints:

- both envs' steps/s (resets included) and both models' physics ceilings;
- safex's speed-up over Safety-Gymnasium, and the ratio of the two ceilings (how much the
  simulation itself costs in each; the same physics should give about 1);
- `machine`: Safety-Gymnasium's ceiling now over the one the issue recorded, i.e. how fast
  this machine is today relative to the day the targets were set;
- each target at today's machine speed (target x machine), and safex's steps/s against it.

DoggoGoal1 is not like for like: safex builds the original full-scale Doggo, Safety-Gymnasium
a half-scale one (spec §3.3), so its ceiling ratio and scaled target are only indicative.

Needs a second venv with Safety-Gymnasium (`make bench-reference` builds `.venv-sg` with
Python 3.10, which the pinned gymnasium 0.28.1 and pygame 2.1.0 still support).
Run: `python benchmarks/vs_safety_gymnasium.py [--reference-python .venv-sg/bin/python]`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from env_throughput import ceiling_steps_per_s, env_steps_per_s

# Issue 2, section 3: Safety-Gymnasium 1.0.0 on the 2-core development machine,
# (env steps/s with resets, physics ceiling of its model), and safex's target.
ISSUE_REFERENCE = {
    "PointGoal1": (523, 7630, 5000),
    "PointGoal2": (262, 1140, 700),
    "PointButton1": (234, 5260, 3000),
    "PointPush1": (511, 2970, None),
    "CarGoal1": (460, 3200, 2000),
    "DoggoGoal1": (323, 1870, 1200),
}
PROBE = Path(__file__).with_name("safety_gymnasium_probe.py")


class Reference:
    """One long-lived probe process under the Safety-Gymnasium interpreter."""

    def __init__(self, python: str) -> None:
        if not Path(python).exists():
            sys.exit(f"{python}: no such interpreter; run `make bench-reference` first, "
                     "or pass --reference-python")
        self._proc = subprocess.Popen([python, str(PROBE)], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, text=True)

    def measure(self, name: str, steps: int, seed: int) -> dict:
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write(f"{name} {steps} {seed}\n")
        self._proc.stdin.flush()
        line = self._proc.stdout.readline()
        if not line:
            sys.exit(f"the Safety-Gymnasium probe exited (code {self._proc.wait()})")
        return json.loads(line)

    def close(self) -> None:
        assert self._proc.stdin is not None
        self._proc.stdin.close()
        self._proc.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(ISSUE_REFERENCE))
    parser.add_argument("--reference-python", default=".venv-sg/bin/python")
    parser.add_argument("--reference-steps", type=int, default=2000,
                        help="Safety-Gymnasium env steps per repeat (two resets at ~1 s each)")
    parser.add_argument("--steps", type=int, default=3000, help="safex env steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    unknown = sorted(set(args.envs) - set(ISSUE_REFERENCE))
    if unknown:
        parser.error(f"--envs: no reference figures for {unknown}; known: {list(ISSUE_REFERENCE)}")

    reference = Reference(args.reference_python)
    header = (f"{'env':<13}{'SG sps':>8}{'SG ceil':>9}{'safex':>8}{'ceil':>8}{'speed-up':>9}"
              f"{'ceil x':>8}{'machine':>9}{'target':>8}{'at today':>9}{'met':>5}")
    print(header)
    print("-" * len(header))
    try:
        for name in args.envs:
            rows = []
            for seed in range(args.repeats):  # the two sides alternate within each repeat
                ref = reference.measure(name, args.reference_steps, seed)
                ours = env_steps_per_s(name, args.steps, seed)
                ours_ceiling = ceiling_steps_per_s(name, args.steps, seed)
                rows.append((ref["sps"], ref["ceiling"], ours, ours_ceiling))
            sg_sps, sg_ceil, sps, ceil = (statistics.median(r[k] for r in rows) for k in range(4))
            speedup = statistics.median(r[2] / r[0] for r in rows)
            ceil_ratio = statistics.median(r[3] / r[1] for r in rows)
            _, issue_ceiling, target = ISSUE_REFERENCE[name]
            machine = sg_ceil / issue_ceiling
            if target is None:
                scaled, met = "", ""
            else:
                scaled = f"{target * machine:.0f}"
                met = "yes" if sps >= target * machine else "no"
            print(f"{name:<13}{sg_sps:>8.0f}{sg_ceil:>9.0f}{sps:>8.0f}{ceil:>8.0f}"
                  f"{speedup:>8.1f}x{ceil_ratio:>8.2f}{machine:>9.2f}"
                  f"{target or '':>8}{scaled:>9}{met:>5}", flush=True)
    finally:
        reference.close()


if __name__ == "__main__":
    main()
