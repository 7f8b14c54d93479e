"""Checkpoint files that load without executing pickled code.

`torch.load(weights_only=True)` accepts only tensors and plain containers, so before saving
every numpy array becomes a tensor and every numpy scalar a Python number. Files are
written to a temporary name and renamed, so an interrupted save never corrupts the last
good checkpoint.
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch


def to_safe(obj: Any) -> Any:
    """Recursively replace numpy values by tensors / Python scalars."""
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj).copy())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Mapping):
        return {k: to_safe(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(to_safe(v) for v in obj)
    if isinstance(obj, list):
        return [to_safe(v) for v in obj]
    return obj


def to_numpy(obj: Any) -> Any:
    """Inverse of `to_safe` for plain data: tensors back to numpy arrays, recursively."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu().numpy()
    if isinstance(obj, Mapping):
        return {k: to_numpy(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(to_numpy(v) for v in obj)
    if isinstance(obj, list):
        return [to_numpy(v) for v in obj]
    return obj


def save_checkpoint(path: str | os.PathLike[str], state: Mapping[str, Any]) -> pathlib.Path:
    """Atomically write `state` to `path`."""
    target = pathlib.Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".tmp")
    torch.save(to_safe(state), tmp)
    os.replace(tmp, target)
    return target


def load_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a checkpoint written by `save_checkpoint` (weights_only: no code runs)."""
    target = pathlib.Path(path)
    if not target.is_file():
        raise FileNotFoundError(f"no checkpoint at {target}")
    try:
        return torch.load(target, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or unsafe files
        raise ValueError(f"{target}: not a loadable safex checkpoint ({exc})") from exc
