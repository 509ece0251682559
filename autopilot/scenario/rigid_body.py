"""The sections of a scenario whose ``vehicle.type`` is ``rigid-body`` (Chapter 3).

A torque-actuated rigid body has an inertia and, optionally, a torque limit (``max_torque_nm``,
the norm of the torque vector); no mass, thrust or gravity. Its laws (``thm3.1`` ... ``thm3.5``,
``cor3.1`` and the full-state baselines ``full3.3``, ``full3.8``) take the gains of Table 3.1
(:data:`SYNC_GAIN_NAMES`), a reference attitude (``spin`` / ``thesis-ch3``, only for the laws that
track one), and per link the two weights k^p_ij (``weight``) and k^d_ij (``weight_d``). Initial
states: the attitude and rate, and the auxiliary systems (3.60): ``qbar_xyzw``,
``beta_frd_rad_s``, ``phi_xyzw``, and ``link_qbar_xyzw`` for every Q-bar_ij a vehicle holds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from autopilot.control.attitude_sync import SYNC_GAIN_COLUMNS, SyncGains, initial_sync_aux
from autopilot.control.reference import SpinReference
from autopilot.control.types import make_gains

from .fields import ScenarioError, known_keys, mapping, number, vec3
from .model import VehicleSetup
from .physical import RigidBodyParams
from .sections import parse_gains

# the document's gain symbols for Chapter 3 (Table 3.1), in the order of SyncGains after the inertia
SYNC_GAIN_NAMES = SYNC_GAIN_COLUMNS
VEHICLE_KEYS = {"type", "inertia_kg_m2", "max_torque_nm"}
AUX_KEYS = {"qbar_xyzw", "beta_frd_rad_s", "phi_xyzw", "link_qbar_xyzw"}
DEFAULT_INERTIA = (20.0, 20.0, 30.0)  # Section 3.7


def unit_quat(v: Any, path: str) -> np.ndarray:
    """A list of four numbers with unit norm (document order x, y, z, w)."""
    ok = isinstance(v, list | tuple) and len(v) == 4 and all(
        isinstance(c, int | float) and not isinstance(c, bool) for c in v)
    if not ok or abs(np.linalg.norm(np.asarray(v, float)) - 1) > 1e-6:
        raise ScenarioError(path, f"must be a unit quaternion (x, y, z, w), got {v!r}")
    return np.asarray(v, float)


def parse_attitude_reference(d: Any, path: str) -> SpinReference:
    """``formation.reference`` of a rigid-body law: none/rest, ``thesis-ch3`` (3.61), or
    ``spin`` {axis, rate_rad_s, amp_rad_s, omega_rad_s, phase_rad, quat0_xyzw}."""
    if d is None:
        return SpinReference.rest()
    d = mapping(d, path, "a mapping with 'type'")
    kind = d.get("type", "rest")
    if kind == "rest":
        known_keys(d, {"type"}, path)
        return SpinReference.rest()
    if kind == "thesis-ch3":
        known_keys(d, {"type"}, path)
        return SpinReference.thesis_ch3()
    if kind == "spin":
        known_keys(d, {"type", "axis", "rate_rad_s", "amp_rad_s", "omega_rad_s", "phase_rad", "quat0_xyzw"}, path)
        try:
            return SpinReference(
                axis=vec3(d.get("axis", [0, 0, 1]), f"{path}.axis"),
                rate_rad_s=number(d, "rate_rad_s", path, 0.0), amp_rad_s=number(d, "amp_rad_s", path, 0.0),
                omega_rad_s=number(d, "omega_rad_s", path, 0.0, lo=0), phase_rad=number(d, "phase_rad", path, 0.0),
                quat0_xyzw=unit_quat(d.get("quat0_xyzw", [0, 0, 0, 1]), f"{path}.quat0_xyzw"))
        except ValueError as e:
            if isinstance(e, ScenarioError):
                raise
            raise ScenarioError(path, str(e)) from None
    raise ScenarioError(f"{path}.type", f"unknown reference type {kind!r} for a rigid body; known: rest, "
                        "thesis-ch3, spin")


def parse_sync_gains(d: Any, path: str) -> dict[str, float]:
    """A mapping of Table 3.1's gain names (:data:`SYNC_GAIN_NAMES`) to numbers >= 0."""
    return parse_gains(d, path, SYNC_GAIN_NAMES)


def _inertia(raw: Any, path: str) -> RigidBodyParams:
    try:
        j = np.asarray(raw, dtype=float)
        j = np.diag(j) if j.shape == (3,) else j
        return RigidBodyParams(1.0, j, 0.0)
    except (TypeError, ValueError) as e:
        raise ScenarioError(path, f"must be 3 numbers or a symmetric positive definite 3x3 matrix: {e}") from None


def _max_torque(d: dict, path: str, default: float | None) -> float | None:
    if "max_torque_nm" not in d:
        return default
    return number(d, "max_torque_nm", path, lo=0, strict_lo=True)


def parse_rigid_vehicle(k: int, v: dict, defaults: dict, base_gains: dict[str, float], init_def: dict, iv: dict
                        ) -> VehicleSetup:
    """One member of a rigid-body formation: ``formation.vehicles[k]``, the ``vehicle`` defaults
    and its ``initial`` entry."""
    path = f"formation.vehicles[{k}]"
    g = dict(base_gains)
    g.update(parse_sync_gains(v.get("gains"), f"{path}.gains"))
    if "inertia_kg_m2" in v:
        body = _inertia(v["inertia_kg_m2"], f"{path}.inertia_kg_m2")
    else:
        body = _inertia(defaults.get("inertia_kg_m2", list(DEFAULT_INERTIA)), "vehicle.inertia_kg_m2")
    max_torque = _max_torque(v, path, _max_torque(defaults, "vehicle", None))
    sync_gains = SyncGains(body.inertia_kg_m2, **{n: g.get(n, 0.0) for n in SYNC_GAIN_NAMES})
    ipath = f"initial.vehicles[id={v['id']}]"
    known_keys(iv, {"id", "quat_xyzw", "rate_frd_rad_s", "aux"}, ipath)
    x0 = np.zeros(13)
    x0[6:10] = unit_quat(iv.get("quat_xyzw", init_def.get("quat_xyzw", [0, 0, 0, 1])), f"{ipath}.quat_xyzw")
    x0[10:13] = vec3(iv.get("rate_frd_rad_s", init_def.get("rate_frd_rad_s", [0, 0, 0])), f"{ipath}.rate_frd_rad_s")
    auxd = dict(mapping(init_def.get("aux"), "initial.defaults.aux"))
    auxd.update(mapping(iv.get("aux"), f"{ipath}.aux"))
    known_keys(auxd, AUX_KEYS, f"{ipath}.aux")
    ident = [0, 0, 0, 1]
    aux0 = initial_sync_aux(unit_quat(auxd.get("qbar_xyzw", ident), f"{ipath}.aux.qbar_xyzw"),
                            vec3(auxd.get("beta_frd_rad_s", [0, 0, 0]), f"{ipath}.aux.beta_frd_rad_s"),
                            unit_quat(auxd.get("phi_xyzw", ident), f"{ipath}.aux.phi_xyzw"))
    link0 = unit_quat(auxd.get("link_qbar_xyzw", ident), f"{ipath}.aux.link_qbar_xyzw")
    # the VTOL fields keep neutral values: the rigid-body runner and vehicle read sync_* instead
    gains = make_gains(1.0, body.inertia_kg_m2, 0.0)
    return VehicleSetup(v["id"], np.zeros(3), gains, body, None, x0, np.zeros((8, 3)), (),
                        sync_gains=sync_gains, sync_aux0=aux0, link_qbar0=link0, max_torque_nm=max_torque)


def check_vehicle_section(defaults: dict) -> None:
    """The ``vehicle`` section of a rigid body: only its keys (a VTOL's mass or thrust is refused)."""
    extra = set(defaults) - VEHICLE_KEYS
    if extra:
        bad = sorted(extra)[0]
        raise ScenarioError(f"vehicle.{bad}", f"a rigid-body vehicle has no {bad}; allowed: "
                            f"{', '.join(sorted(VEHICLE_KEYS))}")


def check_start(scn, start: str) -> None:
    """A rigid-body formation starts at its bodies' initial attitudes ("air") or where they are
    ("keep", an upload); there is no ground to start from (ValueError)."""
    if scn.rigid_body and start not in ("air", "keep"):
        raise ValueError(f"{scn.name} flies rigid bodies: they start at their initial attitude (--start air)")
