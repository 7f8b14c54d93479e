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


def _parse_overrides(pairs: Sequence[str]) -> dict[str, object]:
    """`--set key=value` pairs; values are parsed as YAML scalars (numbers, bools, lists)."""
    import yaml

    overrides: dict[str, object] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects key=value, got {pair!r}")
        overrides[key.strip()] = yaml.safe_load(value)
    return overrides


def _cmd_train(args: argparse.Namespace) -> int:
    import pathlib

    from safex.orchestration.local import train_local
    from safex.orchestration.trial import TrialSpec

    spec = TrialSpec(algo=args.algo, env=args.env, seed=args.seed, total_steps=args.steps,
                     steps_per_epoch=args.steps_per_epoch, num_workers=1,
                     envs_per_worker=args.num_envs, config=_parse_overrides(args.set))
    out = pathlib.Path(args.out or f"runs/{spec.algo}-{spec.env}-s{spec.seed}")
    train_local(spec, out, resume=args.resume, checkpoint_every=args.checkpoint_every)
    return 0


def _cmd_algos(args: argparse.Namespace) -> int:
    from safex.algorithms import registry

    rows = [(key, registry.get_entry(key).summary) for key in registry.available()]
    _print_table(("algorithm", "summary"), rows)
    return 0


def _cmd_explain(args: argparse.Namespace) -> int:
    from safex.algorithms import registry

    entry = registry.get_entry(args.algo)
    cls = registry.config_class(args.algo)
    print(f"{args.algo}: {entry.summary}\n")
    for name, info in cls.model_fields.items():
        annotation = getattr(info.annotation, "__name__", None) or str(info.annotation)
        annotation = annotation.replace("typing.", "")
        print(f"  {name}: {annotation} = {info.default!r}")
        for line in (info.description or "(no description)").splitlines():
            print(f"      {line}")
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

    p = sub.add_parser("train", help="train one algorithm on one env in this process")
    p.add_argument("--algo", required=True, help="registry key, see `safex algos`")
    p.add_argument("--env", required=True, help="e.g. PointGoal1 or Safexp-PointGoal1-v0")
    p.add_argument("--steps", type=int, default=1_000_000, help="total env steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps-per-epoch", type=int, default=30_000)
    p.add_argument("--num-envs", type=int, default=10, help="envs stepped together")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="algorithm config override (repeatable), see `safex explain ALGO`")
    p.add_argument("--out", help="run directory (default runs/ALGO-ENV-sSEED)")
    p.add_argument("--checkpoint-every", type=int, default=5, help="epochs between checkpoints")
    p.add_argument("--resume", action="store_true",
                   help="continue from the run directory's checkpoint")
    p.set_defaults(handler=_cmd_train)

    p = sub.add_parser("algos", help="list the registered algorithms")
    p.set_defaults(handler=_cmd_algos)

    p = sub.add_parser("explain", help="every config field of an algorithm")
    p.add_argument("algo")
    p.set_defaults(handler=_cmd_explain)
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
