"""Field validators of the formation/scenario file: each names the dotted path of what it refuses.

Every check raises :class:`ScenarioError` (a ValueError) with the field's path, so that a program
that loads a file can print one clear line and exit 2; nothing here raises anything else on bad
input, whatever its type.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class ScenarioError(ValueError):
    """A scenario that must not run: ``field`` is the dotted path of the offending entry."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def check_finite(node: Any, path: str) -> None:
    """Every number in the tree must be finite (YAML admits .nan and .inf)."""
    if isinstance(node, dict):
        for k, v in node.items():
            check_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            check_finite(v, f"{path}[{i}]")
    elif isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(path, f"must be a finite number, got {node}")


def mapping(d: Any, path: str, what: str = "a mapping") -> dict:
    """``d`` as a dict (None is an empty one), or a ScenarioError naming ``path``."""
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise ScenarioError(path or "scenario", f"must be {what}, got {d!r}")
    return d


def number(d: dict, key: str, path: str, default: float | None = None, lo: float | None = None,
           hi: float | None = None, strict_lo: bool = False) -> float:
    """``d[key]`` as a float within [lo, hi] (``strict_lo``: > lo); ``default`` when absent."""
    where = f"{path}.{key}" if path else key
    if key not in d or d[key] is None:
        if default is None:
            raise ScenarioError(where, "is required")
        return float(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(where, f"must be a number, got {v!r}")
    v = float(v)
    if lo is not None and (v < lo or (strict_lo and v == lo)):
        raise ScenarioError(where, f"must be {'>' if strict_lo else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise ScenarioError(where, f"must be <= {hi}, got {v}")
    return v


def vec3(v: Any, path: str) -> np.ndarray:
    """A list of three numbers as a (3,) float array."""
    if not isinstance(v, list | tuple) or len(v) != 3 or not all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in v
    ):
        raise ScenarioError(path, f"must be a list of 3 numbers, got {v!r}")
    return np.array(v, dtype=float)


def known_keys(d: dict, allowed: set[str], path: str) -> None:
    """Refuse a key outside ``allowed`` (a typo must not pass silently)."""
    extra = set(d) - allowed
    if extra:
        bad = sorted(extra, key=str)[0]
        raise ScenarioError(f"{path}.{bad}" if path else str(bad),
                            f"unknown key; allowed: {', '.join(sorted(allowed))}")
