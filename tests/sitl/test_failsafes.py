"""Failsafes of real autopilot processes over real UDP MAVLink: the ground station killed mid-flight
(every vehicle takes its NAV_DLL_ACT after COM_DL_LOSS_T), a battery drained to its critical level
(it lands), a reposition beyond the fence (refused) and a breach (GF_ACTION)."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

from autopilot.mavlink.geodesy import Home
from autopilot.mavlink.px4_modes import mode_name
from tests.sitl.harness import NAN, AutopilotProcess, Client, M

HOME = Home()


class Gcs(Client):
    """A ground station that heartbeats (MAV_TYPE_GCS, 1 Hz as QGroundControl) until it is killed."""

    def __init__(self, port: int) -> None:
        super().__init__(port)
        self.alive = threading.Event()
        self.alive.set()
        self._halt = threading.Event()
        self.last_beat = time.monotonic()
        self._thread = threading.Thread(target=self._beat, daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while self.alive.is_set():
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_beat = time.monotonic()
            self._halt.wait(1.0)

    def kill(self) -> None:
        self.alive.clear()
        self._halt.set()  # at once: no heartbeat after this
        self._thread.join(2.0)

    def mode(self) -> str:
        return mode_name(self.latest("HEARTBEAT").custom_mode)


def _takeoff(c: Client, alt: float) -> None:
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, HOME.alt_m + alt) == M.MAV_RESULT_ACCEPTED


def test_ground_station_killed_battery_drained_and_fence(tmp_path):
    options = {
        # at 3x real time (COM_DL_LOSS_T counts wall seconds: a link is lost in the ground station's time);
        # a returns at the 4 m it flies at (the climb to RTL_RETURN_ALT: tests/unit/test_failsafes.py)
        "a": ["--param", "NAV_DLL_ACT=2", "--param", "COM_DL_LOSS_T=5", "--param", "RTL_RETURN_ALT=3"],
        "b": ["--param", "NAV_DLL_ACT=3", "--param", "COM_DL_LOSS_T=5"],
        # 100 mAh, low at 50 %, critical at 45 %: some 10 s of hover, then 8 s of charge for the landing
        "c": ["--param", "BAT_CAPACITY=100", "--param", "COM_LOW_BAT_ACT=2", "--param", "BAT_LOW_THR=0.5",
              "--param", "BAT_CRIT_THR=0.45"],
        "d": ["--param", "GF_MAX_HOR_DIST=20", "--param", "GF_ACTION=3"],
    }
    with ThreadPoolExecutor(4) as pool:  # four interpreters start side by side
        starts = [pool.submit(AutopilotProcess, tmp_path / name, k, ["--speed", "3", *opts])
                  for k, (name, opts) in enumerate(options.items())]
        failed = [f.exception() for f in starts if f.exception() is not None]
        procs = [f.result() for f in starts if f.exception() is None]
    if failed:  # stop every one that did start
        for p in procs:
            p.stop()
        raise failed[0]
    gcss = []
    try:
        gcss = [Gcs(p.gcs_port) for p in procs]
        for g in gcss:
            g.wait_heartbeat()
        a, b, c, d = gcss
        for g in gcss:  # all four climb together
            _takeoff(g, 4.0)
        for g in gcss:
            g.wait_for(lambda p: abs(p.z + 4.0) < 0.3, 30)
        # the ground station of a and b dies: COM_DL_LOSS_T (5 s) after its last heartbeat a returns, b lands
        a.kill()
        b.kill()
        st = a.recv("STATUSTEXT", 12, cond=lambda s: "connection to GCS lost" in s.text)
        detected_a = time.monotonic() - a.last_beat
        assert st is not None and "RTL" in st.text and 5.0 <= detected_a < 6.5, (st.text, detected_a)
        assert a.mode() == "RTL"
        b.wait_for(lambda h: mode_name(h.custom_mode) == "LAND", 3, "HEARTBEAT")  # its own last heartbeat + 5 s
        b.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 30, "HEARTBEAT")
        # c's battery at its critical level: it lands and disarms with charge left
        c.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 40, "HEARTBEAT")
        assert 5 < c.latest("BATTERY_STATUS").battery_remaining < 45
        # d: a reposition 40 m out is refused (GF_MAX_HOR_DIST 20 m), one 15 m out flown; the fence
        # tightened to 10 m under it is a breach: GF_ACTION 3 returns it
        lat, lon, _ = HOME.to_geodetic(40.0, 0.0, -4.0)
        assert d.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, HOME.alt_m + 4) == M.MAV_RESULT_DENIED
        lat, lon, _ = HOME.to_geodetic(15.0, 0.0, -4.0)
        assert d.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, HOME.alt_m + 4) == M.MAV_RESULT_ACCEPTED
        d.wait_for(lambda p: abs(p.x - 15.0) < 0.5, 20)
        d.latest("HEARTBEAT")  # what queued while the others were watched is read now
        d.conn.mav.param_set_send(d.target, 1, b"GF_MAX_HOR_DIST", 10.0, M.MAV_PARAM_TYPE_REAL32)
        st = d.recv("STATUSTEXT", 5, cond=lambda s: "geofence breached" in s.text)
        assert st is not None and d.mode() == "RTL"  # (the text continues in a second chunk)
        # a, returning, lands at home and disarms
        a.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 60, "HEARTBEAT")
        pos = a.latest("LOCAL_POSITION_NED")
        assert abs(pos.x) < 0.5 and abs(pos.y) < 0.5 and pos.z > -0.1
        # every transition is in the vehicles' event logs too, in order
        expected = {"a": ["connection to GCS lost: RTL", "landed", "disarmed"],
                    "b": ["connection to GCS lost: LAND", "landed", "disarmed"],
                    "c": ["low battery", "critical battery", "LAND", "landed", "disarmed"],
                    "d": ["geofence breached", "RTL"]}
        for name, texts in expected.items():
            log = next((tmp_path / name).glob("vehicle-*/flight-*.events.tsv")).read_text()
            at = 0
            for t in texts:
                at = log.find(t, at)
                assert at >= 0, (name, t, log)
    finally:
        for g in gcss:
            g.kill()
            g.close()
        for p in procs:
            p.stop()
