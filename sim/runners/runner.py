"""Single-process scenario runner: all vehicles, the same law code as the vehicle process.

Each control period: every vehicle publishes its exchanged variables (computed from its own state
at t), the runner delivers them through one :class:`DelayLine` per directed link (or directly when
the link has no delay), then :func:`sim.runners.engine.control_period_into` evaluates the laws and advances the
physics under a zero-order hold.
"""

from __future__ import annotations

import math
import time

import numpy as np

from autopilot.control.controllers import FormationController
from autopilot.control.delay_line import warm_kernels as warm_delay_lines
from autopilot.control.packed import exchange_all
from autopilot.scenario import Scenario
from autopilot.scenario.checks import thrust_bound_n

from ..physics.world import Sensors, Wind
from . import engine
from .batch import BatchRunner
from .common import LinkDelivery, RunResult, ScenarioRefused, progress_bar, refuse_uncovered

__all__ = ["PLANTS", "PlantRunner", "RunResult", "Runner", "ScenarioRefused", "make_plant"]


class Runner:
    """Holds the state of one scenario run; :meth:`run` advances it to the end."""

    def __init__(self, scn: Scenario, check: bool = True, compiled: bool = True) -> None:
        """``compiled``: :meth:`run` advances whole chunks of periods in one compiled call
        (:mod:`sim.runners.batch`, the same law code and delay semantics) when the scenario has no wind,
        sensor noise, jitter or loss; False keeps this class's per-period loop (:meth:`step`, the
        reference the batch pass is tested against)."""
        if check:
            refuse_uncovered(scn)
        self.scn = scn
        n = scn.n
        self.n_sub = int(round(scn.physics_rate_hz / scn.control_rate_hz))
        self.dt_ctrl = 1.0 / scn.control_rate_hz
        (self.x, self.aux, self.gain_rows, self.inertia, self.inertia_inv, self.k_omega_axis,
         self.slots) = engine.fleet_arrays(scn)
        # receiver-grouped CSR of directed links: row r = (receiver i, sender j)
        self.nb_dst, self.nb_src, self.nb_weight, self.nb_offset, self.nb_ptr, emus = engine.directed_links(
            scn, self.slots)
        self.msg_dim = scn.law.msg_dim
        self.delivery = LinkDelivery(scn, self.nb_dst, self.nb_src, emus, self.msg_dim, self.dt_ctrl)
        rz = scn.realism
        rng = np.random.default_rng(rz.seed)
        self.sensors = [Sensors(rz.sensor_noise, rng) for _ in range(n)] if rz.sensor_noise else None
        self.winds = [Wind(rz.wind, rng) for _ in range(n)] if rz.wind else None
        self.mixer, self.alloc, self.rotor_lag, self.rotor_thrust, self.rotor_max = (
            engine.rotor_arrays(scn, self.dt_ctrl, self.n_sub))
        self.force_ext = np.zeros((n, 3))
        self.t = 0.0
        self.step_index = 0
        self.max_thrust_cmd = 0.0
        self.min_margin = math.inf
        self.rotor_saturated = np.zeros(n, dtype=bool)
        self.cmd = np.zeros((n, 4))
        self.applied = np.zeros((n, 4))
        self.compiled = compiled and self._batch_semantics_equal()

    def _batch_semantics_equal(self) -> bool:
        """The batch pass flies this scenario sample for sample as :meth:`step` does: no per-vehicle
        random processes (wind, sensor noise) and no random link emulation (jitter, loss: the
        batch pass draws those from its own generator)."""
        rz = self.scn.realism
        ideal = all(e.jitter_s <= 0 and e.loss <= 0 for lk in self.scn.links for e in (lk.emu_ij, lk.emu_ji))
        return rz.wind is None and rz.sensor_noise is None and ideal

    def warm_up(self) -> None:
        """Compile (or load from the disk cache) the kernels on copies of the state, so that a first
        run's compile time is not counted as simulation time. Changes nothing."""
        warm_delay_lines()
        ref = self.scn.reference.array(0.0)
        msgs = exchange_all(self.scn.law.law_id, self.aux.copy(), self.x.copy(), ref, self.gain_rows,
                                   self.inertia, self.k_omega_axis, self.msg_dim)
        nb_msg = msgs[self.nb_src] if self.nb_src.size else np.zeros((0, self.msg_dim))
        self._control(self.aux.copy(), self.x.copy(), self.x.copy(), ref, nb_msg, self.rotor_thrust.copy())

    def _control(self, aux, x, est, ref, nb_msg, rotor_thrust):
        """One period of every vehicle: (x_new, aux_new, cmd, applied, margin, flags), new arrays."""
        rz = self.scn.realism
        n = x.shape[0]
        x_new = np.empty_like(x)
        aux_new = aux.copy()
        cmd = np.zeros((n, 4))
        applied = np.zeros((n, 4))
        margin = np.zeros(n)
        flags = np.zeros((n, 2))
        engine.control_period_into(
            self.scn.law.law_id, aux_new, x, est, ref, self.gain_rows, self.inertia, self.inertia_inv,
            self.k_omega_axis, self.nb_ptr, self.nb_weight, self.nb_offset, nb_msg, self.force_ext,
            self.dt_ctrl, self.n_sub, self.mixer.airframe, self.mixer.inverse, self.mixer.rotor_max_n,
            rz.rotors is not None, rotor_thrust, self.alloc, self.rotor_max, self.rotor_lag,
            rz.ground_down_m is not None, 0.0 if rz.ground_down_m is None else rz.ground_down_m, x_new, cmd, applied,
            margin, flags,
        )
        return x_new, aux_new, cmd, applied, margin, flags

    # ------------------------------------------------------------------------------ one period
    def step(self) -> None:
        scn = self.scn
        t = self.step_index * self.dt_ctrl
        ref = scn.reference.array(t)
        est = self.x if self.sensors is None else np.stack(
            [s.measure(xi, self.dt_ctrl) for s, xi in zip(self.sensors, self.x, strict=True)])
        msgs = exchange_all(scn.law.law_id, self.aux, est, ref, self.gain_rows, self.inertia,
                                   self.k_omega_axis, self.msg_dim)
        rows = msgs[self.nb_src] if self.nb_src.size else np.zeros((0, self.msg_dim))
        nb_msg = self.delivery.deliver(self.step_index, t, rows)
        if self.winds is not None:
            for i, w in enumerate(self.winds):
                self.force_ext[i] = w.drag_force_ned_n(self.x[i, 3:6], w.step(self.dt_ctrl))
        self.x, self.aux, self.cmd, self.applied, margin, flags = self._control(
            self.aux, self.x, est, ref, nb_msg, self.rotor_thrust
        )
        self.max_thrust_cmd = max(self.max_thrust_cmd, float(self.cmd[:, 0].max()))
        self.min_margin = min(self.min_margin, float(margin.min()))
        self.rotor_saturated |= flags[:, 0] > 0
        self.step_index += 1
        self.t = self.step_index * self.dt_ctrl

    # ------------------------------------------------------------------------------ whole run
    def run(self, duration_s: float | None = None, progress: bool = False) -> RunResult:
        scn = self.scn
        duration = scn.duration_s if duration_s is None else duration_s
        if self.compiled and self.step_index == 0:
            return self._run_compiled(duration, progress)
        n_steps = int(round(duration / self.dt_ctrl))
        log_every = max(1, int(round(scn.control_rate_hz / scn.log_rate_hz)))
        n_log = n_steps // log_every + 1
        n = scn.n
        t_log = np.empty(n_log)
        x_log = np.empty((n_log, n, 13))
        a_log = np.empty((n_log, n, 4))
        r_log = np.empty((n_log, 5, 3))
        k_log = 0
        bar, task = progress_bar(scn.name, n_steps) if progress else (None, None)
        self.warm_up()
        wall0 = time.perf_counter()
        try:
            for k in range(n_steps + 1):
                if k % log_every == 0 and k_log < n_log:
                    t_log[k_log] = self.t
                    x_log[k_log] = self.x
                    a_log[k_log] = self.applied if k else self._initial_applied()
                    r_log[k_log] = scn.reference.array(self.t)
                    k_log += 1
                if k == n_steps:
                    break
                self.step()
                if not np.all(np.isfinite(self.x)):
                    raise FloatingPointError(f"state became non-finite at t = {self.t:.4f} s")
                if bar is not None and (k % 500 == 0):
                    bar.update(task, completed=k, simt=f"t={self.t:.1f} s")
        finally:
            if bar is not None:
                bar.update(task, completed=n_steps, simt=f"t={self.t:.1f} s")
                bar.stop()
        wall = time.perf_counter() - wall0
        t_log, x_log, a_log, r_log = t_log[:k_log], x_log[:k_log], a_log[:k_log], r_log[:k_log]
        fe, ve = self._errors(x_log, r_log)
        summary = self._summary(t_log, fe, ve, a_log, wall, duration)
        return RunResult(t_log, x_log, a_log, r_log, fe, ve, summary, wall)

    def _run_compiled(self, duration: float, progress: bool) -> RunResult:
        """:meth:`run` through the batch pass (every vehicle logged), then this runner's state and
        summary as if :meth:`step` had flown it."""
        br = BatchRunner(self.scn, check=False, log_vehicles=list(range(self.scn.n)), chunk_s=0.5)
        res = br.run(duration, progress=progress)
        self.x, self.aux, self.cmd, self.applied = br.x, br.aux, br.cmd, br.applied
        self.rotor_thrust = br.rotor_thrust
        self.step_index = br.k
        self.t = br.k * self.dt_ctrl
        self.max_thrust_cmd = float(br.peaks[0])
        self.min_margin = float(br.peaks[1])
        self.rotor_saturated = br.sat_seen.copy()
        a_log = res.applied_selected.copy()
        if len(a_log):
            a_log[0] = self._initial_applied()
        r_log = self.scn.reference.arrays(res.t)
        fe, ve = self._errors(res.x_selected, r_log)
        wall = res.summary["wall_time_s"]
        summary = self._summary(res.t, fe, ve, a_log, wall, duration)
        return RunResult(res.t, res.x_selected, a_log, r_log, fe, ve, summary, wall)

    def _initial_applied(self) -> np.ndarray:
        out = np.zeros((self.scn.n, 4))
        out[:, 0] = [v.body.mass_kg * v.body.gravity_m_s2 for v in self.scn.vehicles]
        return out

    def _errors(self, x_log: np.ndarray, r_log: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos = x_log[:, :, 0:3]
        vel = x_log[:, :, 3:6]
        ve = np.linalg.norm(vel - r_log[:, None, 1, :], axis=2).max(axis=1)
        if self.scn.n == 1:
            fe = np.linalg.norm(pos[:, 0] - r_log[:, 0, :], axis=1)
            return fe, ve
        rel = pos[:, :, None, :] - pos[:, None, :, :] - (self.slots[:, None, :] - self.slots[None, :, :])
        fe = np.linalg.norm(rel, axis=3).max(axis=(1, 2))
        return fe, ve

    def _summary(self, t: np.ndarray, fe: np.ndarray, ve: np.ndarray, a_log: np.ndarray, wall: float,
                 duration: float) -> dict:
        scn = self.scn
        bound = thrust_bound_n(scn)

        def time_below(err: np.ndarray, tol: float) -> float | None:
            above = np.flatnonzero(err >= tol)
            if above.size == 0:
                return 0.0
            if above[-1] == err.size - 1:
                return None
            return float(t[above[-1] + 1])

        checkpoints = {}
        for tc in (5, 10, 15, 20, 30, 40, 60):
            if tc <= t[-1] + 1e-9:
                k = int(np.argmin(np.abs(t - tc)))
                checkpoints[f"{tc}s"] = {"formation_error_m": float(fe[k]), "velocity_error_m_s": float(ve[k])}
        single = scn.n == 1
        return {
            "scenario": scn.name,
            "law": scn.law.name,
            "equations": scn.law.equations,
            "vehicles": scn.n,
            "vehicle_ids": [v.vid for v in scn.vehicles],
            "duration_s": float(duration),
            "control_rate_hz": scn.control_rate_hz,
            "physics_rate_hz": scn.physics_rate_hz,
            "damping": "matched" if scn.matched_damping else "zoh",
            "final_formation_error_m": None if single else float(fe[-1]),
            "final_tracking_error_m": float(fe[-1]) if single else None,
            "initial_formation_error_m": float(fe[0]),
            "final_velocity_error_m_s": float(ve[-1]),
            "max_thrust_n": float(self.max_thrust_cmd),
            "thrust_bound_n": float(bound),
            "thrust_within_bound": bool(self.max_thrust_cmd <= bound + 1e-9) if np.isfinite(bound) else None,
            "min_extraction_margin_m_s2": float(self.min_margin),
            "time_to_formation_1cm_s": time_below(fe, 0.01),
            "time_to_formation_1mm_s": time_below(fe, 0.001),
            "checkpoints": checkpoints,
            "non_finite": bool(not np.all(np.isfinite(self.x))),
            "rotor_saturation": [bool(s) for s in self.rotor_saturated],
            "conditions": [v.as_dict() for v in scn.verdicts],
            "conditions_passed": all(v.passed for v in scn.verdicts),
            "wall_time_s": wall,
            "real_time_factor": float(duration / wall) if wall > 0 else None,
        }


# ------------------------------------------------------------------------------------ outputs
PLANTS = ("sim", "rotorpy")  # sitl scenario --plant: the in-process engine, or RotorPy's multirotor


def make_plant(kind: str, scn: Scenario, i: int):
    """Vehicle ``i``'s plant of kind ``kind`` (``rotorpy``: RotorPy's Hummingbird, which the
    scenario's body must model), at its initial state, in the air."""
    v = scn.vehicles[i]
    if kind == "rotorpy":
        from ..plants.rotorpy_plant import RotorPyPlant  # the optional extra, imported only when asked for

        plant = RotorPyPlant(v.x0, ground=scn.realism.ground_down_m is not None)
        plant.check_body(v.body)
        return plant
    raise ValueError(f"plant must be one of {', '.join(PLANTS[1:])} here, got {kind!r}")


class PlantRunner(Runner):
    """The scenario with every vehicle's flight software on a plant of its own, behind the
    :class:`autopilot.plant.Plant` boundary: each period the exchanged variables of every vehicle's
    estimate are delivered as :class:`Runner` does, then each vehicle's
    :class:`autopilot.control.controllers.FormationController` (the law, its states, the mixer for
    the plant's airframe) flies its plant one period. The runner for a foreign physics engine
    (``sitl scenario FILE --plant rotorpy``): the law code is the vehicle process's, the physics
    the plant's; a scenario's realism layers are the plant's business."""

    def __init__(self, scn: Scenario, plant: str = "rotorpy", check: bool = True) -> None:
        if scn.rigid_body:
            raise ValueError("a plant runner flies multirotors: Chapter 3's rigid bodies have the attitude runner")
        super().__init__(scn, check=check, compiled=False)
        self.plant_kind = plant
        self.plants = [make_plant(plant, scn, i) for i in range(scn.n)]
        self.controllers = []
        for i, p in enumerate(self.plants):
            rows = slice(self.nb_ptr[i], self.nb_ptr[i + 1])
            self.controllers.append(FormationController(
                scn.law.law_id, self.gain_rows[i], self.inertia[i], self.inertia_inv[i], self.k_omega_axis[i],
                p.airframe.mixer(), self.dt_ctrl, self.msg_dim, aux=self.aux[i], weight=self.nb_weight[rows],
                nb_offset=self.nb_offset[rows]))
        self.x = np.stack([p.x for p in self.plants])
        self.applied = np.stack([p.applied for p in self.plants])

    def warm_up(self) -> None:
        ref = self.scn.reference.array(0.0)
        exchange_all(self.scn.law.law_id, self.aux.copy(), self.x.copy(), ref, self.gain_rows, self.inertia,
                     self.k_omega_axis, self.msg_dim)
        for p, c in zip(self.plants, self.controllers, strict=True):
            c.refs, c.nb_msgs = ref[None], np.zeros((1, len(c.weight), self.msg_dim))
            p.warm_up(c)

    def step(self) -> None:
        scn = self.scn
        t = self.step_index * self.dt_ctrl
        ref = scn.reference.array(t)
        est = np.stack([p.sample[0:13] for p in self.plants])
        msgs = exchange_all(scn.law.law_id, self.aux, est, ref, self.gain_rows, self.inertia, self.k_omega_axis,
                            self.msg_dim)
        rows = msgs[self.nb_src] if self.nb_src.size else np.zeros((0, self.msg_dim))
        nb_msg = self.delivery.deliver(self.step_index, t, rows)
        for i, (p, c) in enumerate(zip(self.plants, self.controllers, strict=True)):
            c.refs, c.nb_msgs = ref[None], nb_msg[self.nb_ptr[i]:self.nb_ptr[i + 1]][None]
            c.aux = self.aux[i]  # the law's states, updated in place
            p.run(c, 1)
            self.cmd[i] = c.cmd
            self.applied[i] = p.applied
            self.x[i] = p.x
            self.max_thrust_cmd = max(self.max_thrust_cmd, float(c.cmd[0]))
            self.min_margin = min(self.min_margin, float(c.margin))
            self.rotor_saturated[i] |= c.saturated
        self.step_index += 1
        self.t = self.step_index * self.dt_ctrl
