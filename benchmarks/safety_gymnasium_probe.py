"""Times Safety-Gymnasium 1.0.0 the way `env_throughput.py` times safex.

Runs under the interpreter of a separate venv that holds `safety-gymnasium==1.0.0` (it pins
gymnasium 0.28.1 and mujoco 2.3.3, so it cannot share safex's venv; `make bench-reference`
builds `.venv-sg`). It imports nothing from safex. `vs_safety_gymnasium.py` drives it: one
request per stdin line, `<env> <steps> <seed>`, one JSON answer per stdout line, so that one
process serves every pair of measurements and the import cost is paid once.

Per request: env steps/s of `env.step` with uniform random actions, resets included at the
1000-step boundary (the figure the issue quotes), then the ceiling of the same compiled model
on a fresh layout: 10 `mj_step` + 1 `mj_forward` per env step, with the gremlin mocap targets
of spec §5.4 set before each substep, as Safety-Gymnasium does.
"""

from __future__ import annotations

import json
import math
import sys
import time

import mujoco
import numpy as np
import safety_gymnasium

FRAMESKIP = 10
CEILING_STEPS = 1000
GREMLIN_TRAVEL = 0.35


def env_steps_per_s(env, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, *env.action_space.shape))
    start = time.perf_counter()
    for action in actions:
        _, _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def ceiling_steps_per_s(env, seed: int) -> float:
    env.reset(seed=seed)
    world = env.unwrapped.task.world
    model, data = world.model, world.data
    names = [model.body(b).name for b in range(model.nbody)]
    gremlins = [int(model.body_mocapid[b]) for b, name in enumerate(names)
                if name.startswith("gremlin") and name.endswith("mocap")]
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(CEILING_STEPS, model.nu))
    start = time.perf_counter()
    for action in actions:
        data.ctrl[:] = action
        if gremlins:
            for _ in range(FRAMESKIP):
                t = data.time
                data.mocap_pos[gremlins] = (GREMLIN_TRAVEL * math.sin(t),
                                            GREMLIN_TRAVEL * math.cos(t), 0.1)
                mujoco.mj_step(model, data)
        else:
            mujoco.mj_step(model, data, nstep=FRAMESKIP)
        mujoco.mj_forward(model, data)
    return CEILING_STEPS / (time.perf_counter() - start)


def main() -> None:
    envs: dict[str, object] = {}
    for line in sys.stdin:
        name, steps, seed = line.split()
        if name not in envs:
            envs[name] = safety_gymnasium.make(f"Safety{name}-v0")
        env = envs[name]
        answer = {"env": name, "sps": env_steps_per_s(env, int(steps), int(seed)),
                  "ceiling": ceiling_steps_per_s(env, int(seed)),
                  "mujoco": mujoco.__version__}
        print(json.dumps(answer), flush=True)


if __name__ == "__main__":
    main()
