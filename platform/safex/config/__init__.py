"""Sweep specification: safe YAML with ``extends:``, a strict schema, and trial expansion.

``load_sweep("experiments/sg6_sweep.yaml")`` reads and validates a sweep without running or
writing anything; ``spec.expand()`` lists its trials and ``plan_summary(spec)`` prints them.
"""

from __future__ import annotations

from safex.config.overrides import SweepOverrides
from safex.config.sweep import (
    Budget,
    Evaluation,
    Resources,
    RobotBudget,
    SweepSpec,
    Tracking,
    TrialPlan,
    TrialResources,
    load_sweep,
    plan_summary,
    tracking_target,
)
from safex.config.yaml_loader import Problem, SweepConfigError

__all__ = [
    "Budget",
    "Evaluation",
    "Problem",
    "Resources",
    "RobotBudget",
    "SweepConfigError",
    "SweepOverrides",
    "SweepSpec",
    "Tracking",
    "TrialPlan",
    "TrialResources",
    "load_sweep",
    "plan_summary",
    "tracking_target",
]
