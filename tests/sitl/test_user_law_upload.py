"""A law from a file, uploaded: four real vehicle processes started without a formation but with
the tutorial's law (``sitl up --law``), the formation checked and uploaded by the ground station
(the law by name and the version of its code), flown from HOLD into formation; an upload whose law
file was edited (another version of the same law) refused by every vehicle with the reason, and
nothing switched."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

from gcs.cli import main as gcs
from sim.swarm.launcher import start_swarm, stop_pids
from tests.sitl.harness import bus_port, free_udp_port

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "laws"
ROOT = Path(__file__).resolve().parents[2]


def _run(capsys, *argv: str) -> tuple[int, str]:
    try:
        code = gcs(list(argv))
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 2
    return code, capsys.readouterr().out


def _law_dir(tmp_path: Path, name: str, edit: bool) -> Path:
    """A folder with the tutorial's law and its formation at rest (a flight from HOLD: the
    document's Section 5.6 reference descends at 1 m/s, into the ground here)."""
    d = tmp_path / name
    d.mkdir()
    src = (EXAMPLE / "pd_consensus.py").read_text()
    if edit:  # one line: the consensus twice as stiff
        old = "scale(k_p, e)), scale(k_v, chi(v_err)))"
        assert old in src
        src = src.replace(old, "scale(2.0 * k_p, e)), scale(k_v, chi(v_err)))")
    (d / "pd_consensus.py").write_text(src)
    data = yaml.safe_load((EXAMPLE / "pd_consensus.yaml").read_text())
    data["formation"]["reference"] = {"type": "rest"}
    (d / "square.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return d


def _watch(capsys, port: str, formation: Path) -> dict:
    code, out = _run(capsys, "--port", port, "watch", "--json", "--wait", "1.5", "--formation", str(formation))
    assert code == 0, out
    return json.loads(out)


def test_a_file_law_is_uploaded_by_name_and_version_and_another_version_is_refused(tmp_path, capsys,
                                                                                   law_registry_restored):
    law = _law_dir(tmp_path, "law", edit=False)
    edited = _law_dir(tmp_path, "edited", edit=True)
    square = law / "square.yaml"
    code, out = _run(capsys, "formation", "check", str(square), "--json")
    assert code == 0 and json.loads(out)["passed"], out
    gport = free_udp_port()
    port = str(gport)
    speed = 4.0
    members, procs, epoch = start_swarm(4, tmp_path / "swarm", None, speed, swarm=f"ul{bus_port(0)}",
                                        bus_port=bus_port(4), gcs_port=gport, api_base=free_udp_port(),
                                        start_delay_s=2.0, laws=[f"{law / 'pd_consensus.py'}:PDConsensus"])
    try:
        while time.time() < epoch + 0.5:
            time.sleep(0.1)
        # another version of the same law (its file edited on the ground station's side): every
        # vehicle refuses it, with both versions in the reason, and nothing is committed
        r = subprocess.run([sys.executable, "-m", "gcs.cli", "--port", port, "formation", "upload",
                            str(edited / "square.yaml"), "--wait", "3"], capture_output=True, text=True, timeout=60,
                           cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        assert r.returncode == 1 and "NOT uploaded" in r.stdout, r.stdout + r.stderr
        assert r.stdout.count("INVALID: law version") == 4, r.stdout
        code, out = _run(capsys, "--port", port, "formation", "upload", str(square))
        assert code == 0 and out.count("active") == 4 and "uploaded: pd-consensus version" in out, out
        version = int(out.split("version ")[-1].split()[0])
        # the estimates' own error (SIM_NOISE 1: 1 cm, correlated) is about the bound checked below: the
        # law's convergence is read without it (as tests/sitl/test_formation_upload.py does)
        assert _run(capsys, "--port", port, "param", "set", "SIM_NOISE", "0", "--all")[0] == 0
        assert _run(capsys, "--port", port, "arm", "--all")[0] == 0
        assert _run(capsys, "--port", port, "takeoff", "3", "--all")[0] == 0
        end = time.monotonic() + 20
        while time.monotonic() < end and {v["mode"] for v in _watch(capsys, port, square)["vehicles"]} != {"HOLD"}:
            time.sleep(0.2)
        w0 = _watch(capsys, port, square)
        code, out = _run(capsys, "--port", port, "formation", "start", "--delay", "1.0")
        assert code == 0 and out.count(f"version {version}") == 4, out
        time.sleep(1.0 + 60.0 / speed)
        w = _watch(capsys, port, square)
        assert {v["mode"] for v in w["vehicles"]} == {"FORMATION"}
        f = w["formation"]
        with capsys.disabled():
            print(f"file law uploaded and flown from HOLD: formation error {w0['formation']['max_error_m']:.2f} m -> "
                  f"{f['max_error_m']:.4f} m after 60 s")
        assert f["max_error_m"] < 0.05, (w0["formation"]["max_error_m"], f)
        assert max(f["velocity_error_m_s"].values()) < 0.05, f
    finally:
        stop_pids([p.pid for p in procs])
    for m in members:
        events = next((tmp_path / "swarm" / f"vehicle-{m.sysid}").glob("*.events.tsv")).read_text()
        assert "formation upload refused: law version" in events and "pd-consensus" in events, events
        stats = json.loads((tmp_path / "swarm" / f"vehicle-{m.sysid}" / "loop_stats.json").read_text())
        assert stats["bus"]["rx_other_version"] == 0 and stats["bus"]["rx_invalid"] == 0, stats["bus"]
