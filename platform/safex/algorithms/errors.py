"""Exceptions of the algorithm layer (dependency-free, so the registry stays torch-free)."""

from __future__ import annotations

__all__ = ["ConfigError", "DuplicateAlgorithmError", "IncompleteEpisodesError",
           "UnknownAlgorithmError"]


class ConfigError(ValueError):
    """An algorithm config is invalid (unknown field, wrong type, bad value, bad batch).

    A ValueError so callers that validate user input generically still catch it.
    """


class UnknownAlgorithmError(LookupError):
    """No algorithm is registered under the requested key."""


class DuplicateAlgorithmError(ValueError):
    """An algorithm key is already taken; keys are stable names and never overwritten."""


class IncompleteEpisodesError(ValueError):
    """A batch holds unfinished episodes and the algorithm learns from whole ones only
    (option discovery's decoders read complete trajectories)."""
