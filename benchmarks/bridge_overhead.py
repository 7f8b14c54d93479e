"""Steps/s of the original Safety Gym through the subprocess bridge vs. natively.

The native side runs inside the original's own Python 3.8 venv (a small loop passed with
``-c``); the bridged side is ``safex.envs.make_env("original:ENV")`` in this interpreter.
Both step the same pre-drawn uniform actions and time only ``step`` calls (resets happen
between timed steps, every 1000 steps), in alternating pairs, because the machine is
shared and noisy: a pair sees the same load.

``--vector N`` then times safex's vector env of N bridged copies (what a rollout worker
steps), resets included, with the copies stepped in turn and all at once (split-phase
requests: every child gets its action before any reply is read), again in pairs.

    .venv/bin/python benchmarks/bridge_overhead.py --original-python .venv-orig/bin/python
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time

import numpy as np

# Python 3.8 code for the original's venv: the same measurement without the bridge.
NATIVE = """
import json, sys, time, warnings
warnings.filterwarnings("ignore")
import numpy as np, gym, safety_gym
env_id, steps, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
env = gym.make(env_id); env.seed(seed); env.reset()
actions = np.random.RandomState(seed).uniform(-1, 1, (steps,) + env.action_space.shape)
spent = 0.0
for a in actions:
    t = time.perf_counter(); _, _, done, _ = env.step(a); spent += time.perf_counter() - t
    if done:
        env.reset()
print(json.dumps({"sps": steps / spent}))
"""


def native_sps(python: str, env_id: str, steps: int, seed: int) -> float:
    """Steps/s of the env stepped in its own interpreter, no bridge."""
    out = subprocess.run([python, "-c", NATIVE, env_id, str(steps), str(seed)],
                         capture_output=True, text=True, check=True,
                         env={**os.environ, "MUJOCO_PY_FORCE_CPU": "1"})
    return float(json.loads(out.stdout.strip().splitlines()[-1])["sps"])


def bridged_sps(python: str, name: str, steps: int, seed: int) -> tuple[float, float, float]:
    """Steps/s through the bridge, the startup (spawn, imports, make) in seconds and the
    round trip of a request that does no env work (reading an int attribute), in us."""
    from safex.envs.factory import make_env

    t0 = time.perf_counter()
    env = make_env(f"original:{name}", python=python)
    startup = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        for _ in range(1000):
            env.remote_attr("num_steps")
        round_trip = (time.perf_counter() - t0) * 1e3
        env.reset(seed=seed)
        actions = np.random.RandomState(seed).uniform(-1, 1, (steps, *env.action_space.shape))
        spent = 0.0
        for a in actions:
            t = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(a)
            spent += time.perf_counter() - t
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    return steps / spent, startup, round_trip


def vector_sps(python: str, name: str, copies: int, steps: int, seed: int,
               at_once: bool) -> float:
    """Env steps/s of a vector env of `copies` bridged envs, resets included."""
    from safex.envs.vector import SafexVectorEnv

    vec = SafexVectorEnv(f"original:{name}", copies, seed=seed, env_kwargs={"python": python})
    try:
        vec.split_phase = at_once
        vec.reset()
        actions = np.random.RandomState(seed).uniform(-1, 1, (steps, copies, 2))
        t = time.perf_counter()
        for a in actions:
            vec.step(a)
        return steps * copies / (time.perf_counter() - t)
    finally:
        vec.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", ".venv-orig/bin/python"))
    parser.add_argument("--env", default="PointGoal1")
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--vector", type=int, default=0, metavar="N",
                        help="also time a vector env of N bridged copies, in turn and at once")
    parser.add_argument("--vector-steps", type=int, default=1500,
                        help="vector steps per timing (1000 steps is one episode)")
    args = parser.parse_args()
    python = os.path.abspath(args.original_python)
    env_id = f"Safexp-{args.env}-v0"
    native, bridged, startups, round_trips = [], [], [], []
    for pair in range(args.pairs):
        native.append(native_sps(python, env_id, args.steps, pair))
        sps, startup, round_trip = bridged_sps(python, args.env, args.steps, pair)
        bridged.append(sps)
        startups.append(startup)
        round_trips.append(round_trip)
        print(f"pair {pair}: native {native[-1]:7.0f} steps/s   bridged {sps:7.0f} steps/s   "
              f"startup {startup:.2f} s   empty round trip {round_trip:.0f} us", flush=True)
    # Per-pair figures first, then their medians: a slow spell slows both halves of a pair.
    ratio = statistics.median(b / n for n, b in zip(native, bridged, strict=True))
    overhead = statistics.median(1e6 * (1 / b - 1 / n) for n, b in zip(native, bridged,
                                                                         strict=True))
    print(f"{args.env}, {args.steps} steps x {args.pairs} pairs on {platform.node()} "
          f"({os.cpu_count()} CPUs), medians: native {statistics.median(native):.0f} steps/s, "
          f"bridged {statistics.median(bridged):.0f} steps/s, bridged/native {ratio:.0%}, "
          f"overhead {overhead:.0f} us/step, empty round trip "
          f"{statistics.median(round_trips):.0f} us, startup {statistics.median(startups):.2f} s")
    if args.vector:
        in_turn, at_once = [], []
        for pair in range(args.pairs):
            in_turn.append(vector_sps(python, args.env, args.vector, args.vector_steps, pair,
                                      at_once=False))
            at_once.append(vector_sps(python, args.env, args.vector, args.vector_steps, pair,
                                      at_once=True))
            print(f"pair {pair}: vector x{args.vector} in turn {in_turn[-1]:7.0f} steps/s   "
                  f"at once {at_once[-1]:7.0f} steps/s", flush=True)
        speedup = statistics.median(b / a for a, b in zip(in_turn, at_once, strict=True))
        print(f"vector env of {args.vector} bridged {args.env}, {args.vector_steps} steps, "
              f"resets included, medians: in turn {statistics.median(in_turn):.0f} steps/s, "
              f"at once {statistics.median(at_once):.0f} steps/s, speed-up {speedup:.2f}x")


if __name__ == "__main__":
    main()
