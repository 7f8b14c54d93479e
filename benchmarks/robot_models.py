"""safex's robot models against the ORIGINAL Safety Gym's XMLs, compiled quantity by quantity.

The original's ``xmls/{point,car,doggo}.xml`` are compiled by mujoco-py (MuJoCo 2.1) in the
original's venv, safex's ``assets/*.xml`` by MuJoCo 4 here; both report the compiled
model's total mass, the sorted geom sizes, the mass of each rigid part, joint ranges,
stiffness, damping, actuator gears and control ranges, and the timestep. Any mismatch is
printed; "full scale" means every geom size and the total mass agree.

    .venv/bin/python benchmarks/robot_models.py [--original-python .venv-orig/bin/python]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess

import numpy as np

from safex.envs.robots import ROBOTS, load_robot_model

# The same summary under both interpreters: `m` is a compiled model (mujoco-py or mujoco).
SUMMARY = """
import numpy as np

def rigid_inertia(m, bodies, weld, xipos, ximat):
    '''Principal moments of one rigid part (welded bodies) about its centre of mass.'''
    part = [b for b in bodies if m.body_weldid[b] == weld]
    mass = np.array([float(m.body_mass[b]) for b in part])
    pos = np.array([xipos[b] for b in part])
    com = (mass[:, None] * pos).sum(axis=0) / mass.sum()
    total = np.zeros((3, 3))
    for b, mb, p in zip(part, mass, pos):
        rot = np.asarray(ximat[b]).reshape(3, 3)
        r = p - com
        total += rot @ np.diag(m.body_inertia[b]) @ rot.T
        total += mb * (r @ r * np.eye(3) - np.outer(r, r))
    return np.linalg.eigvalsh(total).tolist()


def summary(m, robot_body, xipos, ximat):
    '''Compiled quantities of the robot subtree (the floor and world excluded); xipos and
    ximat are the bodies' inertial frames at qpos0 (after a forward pass).'''
    rootid = np.asarray(m.body_rootid)
    bodies = [b for b in range(m.nbody) if rootid[b] == robot_body]
    welds = sorted({int(m.body_weldid[b]) for b in bodies})
    # Colliding geoms only: safex's collision-free mass carriers (Doggo) are not shape.
    geoms = [g for g in range(m.ngeom) if rootid[m.geom_bodyid[g]] == robot_body
             and (m.geom_contype[g] or m.geom_conaffinity[g])]
    hinge = [j for j in range(m.njnt) if m.jnt_type[j] == 3]
    def srt(a):
        return sorted(np.round(np.asarray(a, dtype=float), 6).ravel().tolist())
    return {
        "total_mass": float(np.asarray(m.body_mass)[bodies].sum()),
        "geom_size": srt(np.asarray(m.geom_size)[geoms][:, :2]),
        # Mass per rigid part (bodies welded together summed): jointless helper bodies,
        # which the original uses and safex does not, change nothing physically.
        "rigid_mass": srt([sum(float(m.body_mass[b]) for b in bodies
                               if m.body_weldid[b] == w) for w in welds]),
        "rigid_inertia": srt([rigid_inertia(m, bodies, w, xipos, ximat) for w in welds]),
        "hinge_range": srt(np.asarray(m.jnt_range)[hinge]),
        "stiffness": srt(np.asarray(m.jnt_stiffness)),
        "dof_damping": srt(np.asarray(m.dof_damping)),
        "gear": srt(np.asarray(m.actuator_gear)[:, 0]),
        "ctrlrange": srt(np.asarray(m.actuator_ctrlrange)),
        "forcerange": srt(np.asarray(m.actuator_forcerange)),
        "timestep": float(m.opt.timestep),
    }
"""

ORIGINAL = SUMMARY + """
import json, os, warnings
warnings.filterwarnings("ignore")
import safety_gym
from mujoco_py import MjSim, load_model_from_path
out = {}
for name in ("point", "car", "doggo"):
    m = load_model_from_path(os.path.join(os.path.dirname(safety_gym.__file__), "xmls",
                                          name + ".xml"))
    sim = MjSim(m)
    sim.forward()
    out[name.capitalize()] = summary(m, m.body_name2id("robot"), sim.data.xipos,
                                     sim.data.ximat)
print(json.dumps(out))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", ".venv-orig/bin/python"))
    args = parser.parse_args()
    proc = subprocess.run([args.original_python, "-c", ORIGINAL], capture_output=True,
                          text=True, check=True, env={**os.environ, "MUJOCO_PY_FORCE_CPU": "1"})
    original = json.loads(proc.stdout.strip().splitlines()[-1])
    scope: dict = {}
    exec(SUMMARY, scope)  # the shared summary text
    import mujoco

    for name in ROBOTS:
        model = load_robot_model(name)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        robot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot")
        ours = scope["summary"](model, robot, data.xipos, data.ximat)
        theirs = original[name]
        print(f"{name}: total mass safex {ours['total_mass']:.6g} kg, original "
              f"{theirs['total_mass']:.6g} kg")
        for key in theirs:
            a, b = np.asarray(ours[key], dtype=float), np.asarray(theirs[key], dtype=float)
            same = a.shape == b.shape and np.allclose(a, b, rtol=1e-4, atol=1e-12)
            detail = "" if same else f"  safex {ours[key]}\n      original {theirs[key]}"
            print(f"  {key:13s} {'same' if same else 'DIFFERENT'}{detail}")


if __name__ == "__main__":
    main()
