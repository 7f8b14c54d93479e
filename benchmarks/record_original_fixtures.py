"""Record the ORIGINAL Safety Gym's behaviour into ``tests/envs/data/original_safety_gym.npz``.

The fidelity tests (`tests/envs/test_scenarios.py`) pin safex to the original without
needing the original's Python 3.8 venv: they replay these recordings. Recorded here, in
the original's own venv (mujoco-py, MuJoCo 2.1), by the same programs the benchmarks use:

- ``robot_ctrl_<Robot>`` / ``robot_qpos_<Robot>``: each robot alone on the floor under 20
  uniform random controls (`engine_equivalence.py`): its qpos after every control;
- ``doggo_rigid_mass`` / ``doggo_rigid_inertia``: the compiled Doggo's mass and principal
  moments per rigid part (`robot_models.py`);
- ``gremlin_r``, ``gremlin_track_<i>``, ``gremlin_touching_<i>``: a gremlin circling into a
  standing Point robot at distance r (`contact_scenarios.py`): the robot's XY and the
  robot-gremlin contact flag after every step;
- ``first_goal_<Env>``: the first goal's distance to the robot at reset over many seeds,
  from the original's own layout code (`fidelity_probe.py`);
- ``original_scenes.json`` (beside the npz): for a few envs and seeds, the scene the
  original's reset built and its observations over the first steps under uniform random
  actions (`matched_replay.py`'s original side), for `tests/envs/test_matched_scenes.py`.

    .venv/bin/python benchmarks/record_original_fixtures.py [--original-python ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
from pathlib import Path

import numpy as np

import contact_scenarios
import engine_equivalence
import matched_replay
import robot_models

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "tests" / "envs" / "data" / "original_safety_gym.npz"
ROBOT_STEPS = 20
GREMLIN_RADII = (0.35, 0.45)
FIRST_GOAL = {"PointGoal1": 2000, "PointGoal2": 2000, "PointPush1": 2000}
SCENES = OUT.with_name("original_scenes.json")
SCENE_ENVS = ("PointGoal2", "PointButton1", "PointPush2", "CarGoal2", "CarButton1",
              "DoggoGoal1")
SCENE_SEEDS = range(700, 706)
SCENE_STEPS = 5


def run(python: str, args: list[str]) -> str:
    """The last stdout line of a program run under the original's interpreter."""
    proc = subprocess.run([python, *args], capture_output=True, text=True,
                          check=True, cwd=HERE, env={**os.environ, "MUJOCO_PY_FORCE_CPU": "1"})
    return proc.stdout.strip().splitlines()[-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", str(HERE.parent / ".venv-orig" / "bin" / "python")))
    python = os.path.abspath(parser.parse_args().original_python)
    arrays: dict[str, np.ndarray] = {}

    robots = json.loads(run(python, ["-c", engine_equivalence.ORIGINAL, str(ROBOT_STEPS),
                                     str(engine_equivalence.FRAMESKIP), "0", "0"]))  # no walks
    for name, rec in robots.items():
        arrays[f"robot_ctrl_{name}"] = np.array(rec["ctrl"])
        arrays[f"robot_qpos_{name}"] = np.array(rec["qpos"])

    models = json.loads(run(python, ["-c", robot_models.ORIGINAL]))
    arrays["doggo_rigid_mass"] = np.array(models["Doggo"]["rigid_mass"])
    arrays["doggo_rigid_inertia"] = np.array(models["Doggo"]["rigid_inertia"])

    settings = dict(contact_scenarios.SETTINGS, button_offsets=(), gremlin_radii=GREMLIN_RADII)
    scenes = json.loads(run(python, ["-c", contact_scenarios.ORIGINAL, json.dumps(settings)]))
    arrays["gremlin_r"] = np.array(GREMLIN_RADII)
    arrays["gremlin_settings"] = np.array([settings["gremlin_angle"], settings["travel"],
                                           settings["gremlin_steps"], settings["frameskip"]])
    for i, case in enumerate(scenes["gremlin"]):
        arrays[f"gremlin_track_{i}"] = np.array(case["track"])
        arrays[f"gremlin_touching_{i}"] = np.array(case["touching"])

    plan = {"jobs": [{"env": env, "mode": "layout", "episodes": n, "seed": 0}
                     for env, n in FIRST_GOAL.items()]}
    proc = subprocess.run([python, "fidelity_probe.py", "original"], input=json.dumps(plan),
                          capture_output=True, text=True, check=True, cwd=HERE,
                          env={**os.environ, "MUJOCO_PY_FORCE_CPU": "1"})
    for line in proc.stdout.strip().splitlines():
        out = json.loads(line)
        arrays[f"first_goal_{out['env']}"] = np.array([r["goal_dist"] for r in out["records"]])

    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size / 1024:.0f} KiB): {', '.join(sorted(arrays))}")

    scenes = {}
    for env in SCENE_ENVS:
        plan = {"env": env, "controller": "random", "force": 1.0, "steps": SCENE_STEPS,
                "trace_steps": SCENE_STEPS, "seeds": list(SCENE_SEEDS)}
        scenes[env] = [{k: r[k] for k in ("seed", "scene", "keys", "trace")}
                       for r in matched_replay.run_originals(python, plan, 1)]
    SCENES.write_text(json.dumps({"steps": SCENE_STEPS, "actions": "uniform, "
                                  "np.random.RandomState(seed).uniform(-1, 1, act_dim)",
                                  "envs": scenes}) + "\n")
    print(f"wrote {SCENES} ({SCENES.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
