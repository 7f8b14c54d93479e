"""The `safex` command line.

Each subcommand imports what it needs inside its handler, so `safex --help` and light
commands stay fast and never pull torch, ray or mlflow.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

Handler = Callable[[argparse.Namespace], int]


def _cmd_envs(args: argparse.Namespace) -> int:
    from safex.envs import SUITE
    from safex.envs.suite import act_dim, obs_dim

    rows = []
    for spec in SUITE.values():
        if args.level is not None and spec.level != args.level:
            continue
        elements = [f"{g.kind}:{g.count}{'(c)' if g.constrained else '(u)'}" for g in spec.elements]
        if spec.box is not None:
            elements.insert(0, "box")
        rows.append((spec.env_id, spec.robot, spec.task, str(spec.level), str(obs_dim(spec)),
                     str(act_dim(spec)), ", ".join(spec.constrained_kinds) or "-",
                     " ".join(elements) or "-"))
    header = ("id", "robot", "task", "level", "obs", "act", "constrained", "elements")
    _print_table(header, rows)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from safex.envs.rollout import random_rollout_table

    print(f"Random-policy rollout, {args.steps} steps per env, seed {args.seed}", flush=True)
    rows = random_rollout_table(args.envs, steps=args.steps, seed=args.seed, progress=True)
    _print_table(("env", "episodes", "return/ep", "cost/ep", "cost rate", "steps/s"), rows)
    return 0


def _print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="safex", description="Constrained-RL experiments on the Safety Gym suite."
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("envs", help="list the 27 environments")
    p.add_argument("--level", type=int, choices=(0, 1, 2), help="only this level")
    p.set_defaults(handler=_cmd_envs)

    p = sub.add_parser("demo", help="random-policy rollout of the SG6 environments")
    p.add_argument("--envs", nargs="+", default=["PointGoal1", "PointGoal2", "PointButton1",
                                                  "PointPush1", "CarGoal1", "DoggoGoal1"])
    p.add_argument("--steps", type=int, default=2000, help="env steps per environment")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(handler=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from safex import __version__

        print(__version__)
        return 0
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        return handler(args)
    except (ValueError, KeyError, FileNotFoundError) as exc:
        print(f"safex {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
