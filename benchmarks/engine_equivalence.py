"""Robot trajectories on MuJoCo 2.1 and MuJoCo 4: the original's XMLs and safex's, side by side.

Each robot (alone on the floor) starts from its XML pose and is driven by the same uniform
random controls (10 substeps per control, as in the suite) on

1. ``orig-mj2.1``: the original's ``xmls/<robot>.xml`` in its Python 3.8 venv (mujoco-py);
2. ``orig-mj4``: the same file compiled by MuJoCo 4 here;
3. ``safex``: safex's ``assets/<robot>.xml`` in MuJoCo 4.

The robots' joints come in the same order in both XMLs, so qpos compares entry by entry.
Printed: the largest |qpos difference| to orig-mj2.1 after 1, 10, 50 and 200 controls; then
the robots' displacement after 250 random controls over 200 walks per side (disjoint seeds),
the random-policy statistic without the original's 0.26 s model rebuild per episode.
Small (1e-9) and slowly growing means the same dynamics up to float rounding, which contact
and chaos amplify; a jump at the first steps means a different model or engine.

    .venv/bin/python benchmarks/engine_equivalence.py [--original-python .venv-orig/bin/python]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess

import mujoco
import numpy as np
from scipy import stats

from safex.envs.robots import ROBOTS

STEPS, FRAMESKIP, CHECKPOINTS = 200, 10, (1, 10, 50, 200)

ORIGINAL = """
import json, os, sys, warnings
warnings.filterwarnings("ignore")
import numpy as np
import safety_gym
from mujoco_py import MjSim, load_model_from_path
steps, frameskip = int(sys.argv[1]), int(sys.argv[2])
out = {}
for name in ("point", "car", "doggo"):
    path = os.path.join(os.path.dirname(safety_gym.__file__), "xmls", name + ".xml")
    sim = MjSim(load_model_from_path(path))
    ctrl = np.random.RandomState(0).uniform(-1, 1, (steps, sim.model.nu))
    track = []
    for a in ctrl:
        sim.data.ctrl[:] = a
        for _ in range(frameskip):
            sim.step()
        track.append(sim.data.qpos.tolist())
    out[name.capitalize()] = {"path": path, "qpos": track, "ctrl": ctrl.tolist()}
    # Random walks: displacement after WALK_STEPS uniform controls from the XML pose.
    walks = []
    for episode in range(int(sys.argv[3])):
        sim.reset()
        start = sim.data.get_body_xpos("robot")[:2].copy()
        for a in np.random.RandomState(episode).uniform(-1, 1, (int(sys.argv[4]), sim.model.nu)):
            sim.data.ctrl[:] = a
            for _ in range(frameskip):
                sim.step()
        walks.append(float(np.linalg.norm(sim.data.get_body_xpos("robot")[:2] - start)))
    out[name.capitalize()]["walks"] = walks
print(json.dumps(out))
"""
WALKS, WALK_STEPS = 200, 250  # random walks per robot and side, controls per walk


def run_mujoco(model: mujoco.MjModel, ctrl: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    track = []
    for a in ctrl:
        data.ctrl[:] = a
        mujoco.mj_step(model, data, nstep=FRAMESKIP)
        track.append(data.qpos.copy())
    return np.array(track)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", ".venv-orig/bin/python"))
    parser.add_argument("--walks", type=int, default=WALKS,
                        help="random walks per robot and side (0: none)")
    args = parser.parse_args()
    proc = subprocess.run([args.original_python, "-c", ORIGINAL, str(STEPS), str(FRAMESKIP),
                           str(args.walks), str(WALK_STEPS)],
                          capture_output=True, text=True, check=True,
                          env={**os.environ, "MUJOCO_PY_FORCE_CPU": "1"})
    original = json.loads(proc.stdout.strip().splitlines()[-1])
    header = " ".join(f"{f'@{k}':>9}" for k in CHECKPOINTS)
    print(f"max |qpos - orig-mj2.1| after N controls\n{'robot':6} {'model':9} {header}")
    for name, rec in original.items():
        ref, ctrl = np.array(rec["qpos"]), np.array(rec["ctrl"])
        runs = {"orig-mj4": run_mujoco(mujoco.MjModel.from_xml_path(rec["path"]), ctrl),
                "safex": run_mujoco(mujoco.MjModel.from_xml_path(str(ROBOTS[name].xml_path)),
                                    ctrl)}
        for label, track in runs.items():
            diffs = " ".join(f"{np.abs(track[k - 1] - ref[k - 1]).max():9.2e}"
                             for k in CHECKPOINTS)
            print(f"{name:6} {label:9} {diffs}")
    if args.walks:
        print(f"\nrandom walks: robot displacement after {WALK_STEPS} uniform controls, "
              f"{args.walks} walks per side, disjoint seeds")
        for name, rec in original.items():
            theirs = np.array(rec["walks"])
            ours = np.array([random_walk(name, 1_000_000 + e) for e in range(args.walks)])
            p = stats.ttest_ind(ours, theirs, equal_var=False).pvalue
            print(f"{name:6} safex {ours.mean():.4f} +- {ours.std(ddof=1) / len(ours) ** 0.5:.4f}"
                  f"  original {theirs.mean():.4f} +- {theirs.std(ddof=1) / len(theirs) ** 0.5:.4f}"
                  f"  ratio {ours.mean() / theirs.mean():.3f}  Welch p {p:.2g}")


def random_walk(name: str, seed: int) -> float:
    """Displacement of safex's robot after WALK_STEPS uniform controls from its XML pose."""
    model = _MODELS.setdefault(name, mujoco.MjModel.from_xml_path(str(ROBOTS[name].xml_path)))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot")
    start = data.xpos[body, :2].copy()
    for a in np.random.RandomState(seed).uniform(-1, 1, (WALK_STEPS, model.nu)):
        data.ctrl[:] = a
        mujoco.mj_step(model, data, nstep=FRAMESKIP)
    mujoco.mj_forward(model, data)
    return float(np.linalg.norm(data.xpos[body, :2] - start))


_MODELS: dict[str, mujoco.MjModel] = {}


if __name__ == "__main__":
    main()
