"""Latency of formation links: what a file's ``delay_ij``/``latency`` entries and ``--latency`` say.

One direction of a link j -> i is a :class:`LinkEmulation` (the document's delay tau_ij(t), plus
jitter and loss); the swarm's receivers and the single-process runner apply it the same way
(``autopilot.swarm.emulation``). This module only parses and validates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from autopilot.control.delay_line import DelaySpec

from .fields import ScenarioError, known_keys


@dataclass(frozen=True)
class LinkEmulation:
    """One direction of a link: what the receiver does to the sender's packets."""

    delay: DelaySpec = field(default_factory=DelaySpec)
    jitter_s: float = 0.0
    loss: float = 0.0
    burst_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.jitter_s) and self.jitter_s >= 0):
            raise ValueError(f"jitter_s must be >= 0, got {self.jitter_s}")
        if not (0.0 <= self.loss < 1.0):
            raise ValueError(f"loss must be in [0, 1), got {self.loss}")
        if not (math.isfinite(self.burst_s) and self.burst_s >= 0):
            raise ValueError(f"burst_s must be >= 0, got {self.burst_s}")

    def bound_s(self) -> float:
        """Largest total delay (s) a sample can see: the delay bound plus the jitter."""
        return self.delay.bound_s() + self.jitter_s

    @property
    def is_ideal(self) -> bool:
        """No delay, no jitter, no loss."""
        return self.delay.is_constant and self.delay.tau_s == 0 and self.jitter_s == 0 and self.loss == 0

    def describe(self) -> str:
        d = self.delay
        s = f"{d.tau_s:g} s" if d.is_constant else (
            f"{d.tau_s:g}|sin({d.omega_rad_s:g} t)| s" if d.kind == "abs_sine" else f"periodic <= {d.bound_s():g} s")
        if self.jitter_s:
            s += f" + jitter {self.jitter_s * 1000:g} ms"
        if self.loss:
            s += f", loss {self.loss:.0%}" + (f" in {self.burst_s * 1000:g} ms bursts" if self.burst_s else "")
        return s


def parse_delay(v: Any, path: str) -> LinkEmulation:
    """Seconds (a constant delay) or a mapping: kind (constant | abs_sine | periodic), tau_s,
    omega_rad_s, offset_s, harmonics, and the link's jitter_s, loss and burst_s."""
    if isinstance(v, int | float) and not isinstance(v, bool):
        if v < 0:
            raise ScenarioError(path, f"a delay must be >= 0, got {v}")
        return LinkEmulation(DelaySpec("constant", float(v)))
    if not isinstance(v, dict):
        raise ScenarioError(path, f"must be seconds or a mapping with 'kind', got {v!r}")
    known_keys(v, {"kind", "tau_s", "omega_rad_s", "offset_s", "harmonics", "jitter_s", "loss", "burst_s"}, path)
    kind = v.get("kind", "constant")
    try:
        harmonics = tuple(tuple(float(x) for x in h) for h in v.get("harmonics", ()))
        if any(len(h) != 3 for h in harmonics):
            raise ValueError("each harmonic is [amplitude_s, omega_rad_s, phase_rad]")
        spec = DelaySpec(kind, float(v.get("tau_s", 0.0)), float(v.get("omega_rad_s", 0.5)),
                         float(v.get("offset_s", 0.0)), harmonics)
        return LinkEmulation(spec, float(v.get("jitter_s", 0.0)), float(v.get("loss", 0.0)),
                             float(v.get("burst_s", 0.0)))
    except (TypeError, ValueError) as e:
        raise ScenarioError(path, str(e)) from None


def parse_latency_spec(text: str) -> dict:
    """``sitl up --latency SPEC`` -> the mapping a formation file's latency entry takes.

    SPEC is a delay then optional ``key=value`` items, comma separated: ``0.2`` (constant, s),
    ``abs_sine:0.3`` or ``abs_sine:0.3:0.5`` (tau~|sin(omega t)|), then ``jitter=0.01``,
    ``loss=0.05``, ``burst=0.2`` (s). Example: ``0.1,jitter=0.005,loss=0.02,burst=0.05``."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise ScenarioError("--latency", "empty latency spec")
    out: dict[str, Any] = {}
    head, rest = parts[0], parts[1:]
    try:
        if "=" in head:
            rest = parts
            out["kind"] = "constant"
        elif head.startswith("abs_sine:") or head.startswith("abs-sine:"):
            nums = [float(x) for x in head.split(":")[1:]]
            out.update(kind="abs_sine", tau_s=nums[0])
            if len(nums) > 1:
                out["omega_rad_s"] = nums[1]
        else:
            out.update(kind="constant", tau_s=float(head))
        keys = {"jitter": "jitter_s", "loss": "loss", "burst": "burst_s"}
        for item in rest:
            k, _, val = item.partition("=")
            if k.strip() not in keys:
                raise ValueError(f"unknown item {item!r}; known: jitter=S, loss=FRACTION, burst=S")
            out[keys[k.strip()]] = float(val)
    except (ValueError, IndexError) as e:
        raise ScenarioError("--latency", f"{text!r}: {e}") from None
    parse_delay(out, "--latency")  # validate now
    return out


def with_latency(data: Any, spec: dict) -> Any:
    """The scenario mapping with every link's latency replaced by ``spec`` (both directions)."""
    if not isinstance(data, dict) or not isinstance(data.get("formation"), dict):
        return data
    data = dict(data)
    fm = dict(data["formation"])
    fm["latency"] = {"default": dict(spec)}
    links = []
    for lk in fm.get("links", []) or []:
        if isinstance(lk, dict):
            lk = {k: v for k, v in lk.items() if k not in ("delay_ij", "delay_ji")}
        links.append(lk)
    fm["links"] = links
    data["formation"] = fm
    return data
