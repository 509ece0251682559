"""Laws from outside the package: a file named in the scenario (relative to it) is loaded,
registered and checked by what it declares; a bad file is refused with the file, the line and
the reason before anything flies."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from autopilot.control import laws
from autopilot.scenario import load_scenario
from autopilot.scenario.fields import ScenarioError
from autopilot.scenario.user_laws import is_file_reference, load_law

pytestmark = pytest.mark.usefixtures("law_registry_restored")
ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "laws" / "pd_consensus.yaml"


def _scenario_with(tmp_path: Path, law_ref: str, law_text: str | None = None, name: str = "mylaw.py") -> Path:
    if law_text is not None:
        (tmp_path / name).write_text(textwrap.dedent(law_text))
    scn = EXAMPLE.read_text().replace("law: ./pd_consensus.py:PDConsensus", f"law: {law_ref}")
    path = tmp_path / "formation.yaml"
    path.write_text(scn)
    return path


def test_the_example_law_loads_from_its_file_registers_and_is_checked_by_its_declared_condition():
    scn = load_scenario(str(EXAMPLE))
    law = scn.law
    assert law.name == "pd-consensus" and law.source == str(EXAMPLE.with_suffix(".py"))
    assert laws.LAWS["pd-consensus"] is law and laws.law_spec("pd-consensus") is law
    assert law.msg_dim == 9 and law.msg_fields == ("pos", "vel", "acc")
    names = [v.name for v in scn.verdicts]
    assert names.count("pd_consensus_force_bound") == 4 and "graph_connected" in names
    assert all(v.passed for v in scn.verdicts), [v.detail for v in scn.verdicts if not v.passed]
    # the declared defaults fill the gains the file leaves out
    assert scn.vehicles[0].gains.k_q == 20.0 and scn.vehicles[0].gains.k_p == 0.2
    # loading it again is the same law
    assert load_scenario(str(EXAMPLE)).law is law


def test_a_law_that_declares_no_conditions_is_refused_unless_unchecked(tmp_path):
    text = (ROOT / "examples/laws/pd_consensus.py").read_text().replace(
        "conditions=(force_bound_condition,),", "").replace('"pd-consensus"', '"pd-consensus-unchecked"')
    path = _scenario_with(tmp_path, "./bare.py:PDConsensus", text, "bare.py")
    scn = load_scenario(str(path))
    bad = [v for v in scn.verdicts if not v.passed]
    assert [v.name for v in bad] == ["conditions_declared"]
    assert "declares no conditions" in bad[0].detail and "--unchecked" in bad[0].detail


def test_a_gain_outside_its_declared_range_is_refused(tmp_path):
    path = _scenario_with(tmp_path, str(ROOT / "examples/laws/pd_consensus.py") + ":PDConsensus")
    path.write_text(path.read_text().replace("gains: {k_p: 0.2, k_v: 1.0}", "gains: {k_p: 0.2, k_v: 50.0}"))
    bad = [v for v in load_scenario(str(path)).verdicts if not v.passed and v.name == "gain_range"]
    assert len(bad) == 4 and "k_v = 50 outside the declared [0.01, 20]" in bad[0].detail


@pytest.mark.parametrize("ref,text,match", [
    ("./missing.py:Law", None, r"law file .*missing.py does not exist"),
    ("./mylaw.py:Law", "x = 1\ndef f(:\n", r"mylaw.py:2: SyntaxError"),
    ("./mylaw.py:Law", "import math\n\nraise RuntimeError('no ' + 'law')\n", r"mylaw.py:3: RuntimeError: no law"),
    ("./mylaw.py:Law", "import not_a_module_here\n", r"mylaw.py:1: ModuleNotFoundError"),
    ("./mylaw.py:Law", "Other = 1\n", r"mylaw.py has no 'Law'"),
    ("./mylaw.py:Law", "Law = {'name': 'x'}\n", r"mylaw.py:Law is a dict, not a LawDecl"),
    ("thm9.9", None, r"unknown law 'thm9.9'; known laws: .*thm5.1.*entry point of vtol_sitl.laws"),
])
def test_a_bad_law_reference_is_refused_with_file_line_and_reason(tmp_path, ref, text, match):
    path = _scenario_with(tmp_path, ref, text)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(str(path))


def test_a_law_named_like_a_document_law_is_refused(tmp_path):
    text = (ROOT / "examples/laws/pd_consensus.py").read_text().replace('"pd-consensus"', '"thm5.1"')
    path = _scenario_with(tmp_path, "./clash.py:PDConsensus", text, "clash.py")
    with pytest.raises(ScenarioError, match="declares law 'thm5.1', which document already declares"):
        load_scenario(str(path))


def test_references():
    assert is_file_reference("./my_law.py:MyLaw") and is_file_reference("/abs/x.py:L")
    assert not is_file_reference("thm5.1") and not is_file_reference("x.py") and not is_file_reference("x.txt:L")
    assert load_law("thm5.1") is laws.LAWS["thm5.1"]


def test_a_law_registered_after_the_kernels_compiled_reaches_them(tmp_path, rng):
    """A process that compiled the dispatch's callers (here laws.exchange) before a user's law was
    registered runs the new law through them, not NaN (jit.invalidate after laws.refresh)."""
    from tests.unit.test_registry import law_inputs

    aux, est, ref, nb, gains = law_inputs(rng)
    laws.exchange(laws.LAWS["thm5.1"].law_id, aux, est, ref, gains)  # compiled against today's dispatch
    text = (ROOT / "examples/laws/pd_consensus.py").read_text().replace('"pd-consensus"', '"pd-late"')
    law = load_scenario(str(_scenario_with(tmp_path, "./late.py:PDConsensus", text, "late.py"))).law
    row = laws.exchange(law.law_id, aux, est, ref, gains)
    assert list(row) == [*est.pos_ned_m, *est.vel_ned_m_s, *aux.memo]
    out = laws.evaluate(law.law_id, aux, est, ref, nb, gains)
    assert np.isfinite(out.thrust_n) and out.thrust_n > 0


def test_the_upload_names_a_file_law_and_its_version_and_a_vehicle_checks_both(tmp_path):
    import yaml

    from autopilot.scenario.files import parse_text, upload_text

    scn = load_scenario(str(EXAMPLE))
    law = scn.law
    text = upload_text(scn)
    fm = yaml.safe_load(text)["formation"]
    assert fm["law"] == "pd-consensus" and fm["law_version"] == f"{laws.law_version(law):08x}"
    assert parse_text(text).law is law  # a vehicle holding the law (loaded with --law) accepts it
    # another version of the law: refused, both versions named
    with pytest.raises(ScenarioError, match=r"law version [0-9a-f]{8} here, 0badc0de uploaded \(pd-consensus"):
        parse_text(text.replace(fm["law_version"], "0badc0de"))
    with pytest.raises(ScenarioError, match="8 lower-case hex digits"):
        parse_text(text.replace(fm["law_version"], "xyz"))
    # a text never makes the vehicle import a file, and a law it does not hold says how to load it
    with pytest.raises(ScenarioError, match="names its law, not a file"):
        parse_text(EXAMPLE.read_text())
    with pytest.raises(ScenarioError, match="no law 'pd-other' on this vehicle: start it with --law"):
        parse_text(text.replace("law: pd-consensus", "law: pd-other"))
    # the document's laws carry their version too, and the same sources give the same on every host
    doc = yaml.safe_load(upload_text(load_scenario("thesis-6.1")))["formation"]
    assert doc["law"] == "thm6.1" and doc["law_version"] == f"{laws.law_version(laws.LAWS['thm6.1']):08x}"


def test_the_law_version_follows_the_source_and_not_the_compiler(tmp_path):
    """The version is a hash of the sources a law's code reaches (its callees' files included), the
    same compiled or not; an edit of a file it reaches changes it."""
    import subprocess
    import sys

    code = ("from autopilot.control import laws; d = laws.LAWS['thm5.1']; "
            "print(f'{laws.law_version(d):08x}', f'{laws.law_version(laws.SYNC_LAWS[\"thm3.2\"]):08x}')")
    env = {**__import__("os").environ, "PYTHONPATH": str(ROOT)}
    jit = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    nojit = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                           env={**env, "SITL_NO_JIT": "1"})
    assert jit.returncode == 0 and nojit.returncode == 0, jit.stderr + nojit.stderr
    assert jit.stdout == nojit.stdout
    here = f"{laws.law_version(laws.LAWS['thm5.1']):08x}"
    assert jit.stdout.split()[0] == here
    # saturation.py (chi of (2.33)) is reached through the law's callees: an edit there is a new version
    from autopilot.control import jit as jit_mod

    files, _ = jit_mod.kernel_sources(laws.LAWS["thm5.1"].evaluate)
    assert any(f.endswith("saturation.py") for f in files)


_EXAMPLE_LAW = (ROOT / "examples/laws/pd_consensus.py").read_text()


@pytest.mark.parametrize("old,new,match", [
    # numba cannot compile it: the line of the law's file that numba stopped at
    ("    cmd = under_force(est, force, gains)\n",
     "    cmd = under_force(est, force, gains)\n    force = sub(force, 'a string')\n",
     r"mylaw.py:LINE: pd_consensus, the law's evaluate: numba cannot compile it: TypingError: No implementation "
     r"of function .*sub.* >>> sub\(float64, unicode_type\)"),
    ("def pd_consensus(aux, est, ref, nb, gains):", "def pd_consensus(aux, est, ref, gains):",
     r"mylaw.py:LINE: pd_consensus\(aux, est, ref, gains\): the law's evaluate takes \(aux, est, ref, nb, gains\)"),
    ("    cmd = under_force(est, force, gains)\n",
     "    force = scale(math.nan, force)\n    cmd = under_force(est, force, gains)\n",
     r"mylaw.py:\d+: pd_consensus returns a non-finite thrust_n \(nan\) on the probe \(a vehicle hovering at rest"),
    ('Var("acc", 3, "dv_j/dt, NED m/s^2")),', 'Var("acc", 3, "dv_j/dt, NED m/s^2"), Var("extra", 3)),',
     r"mylaw.py:\d+: ValueError: law 'pd-consensus': exchanges 12 floats, more than a packet row holds \(9\)"),
    ("    return msg9(est.pos_ned_m, est.vel_ned_m_s, aux.memo)\n",
     "    return (est.pos_ned_m[0], est.pos_ned_m[1], est.pos_ned_m[2])\n",
     r"mylaw.py:\d+: exchange returns 3 values: a law's exchange returns a row of 9, its declared 9 \(pos, vel, acc\)"),
])
def test_a_law_that_cannot_fly_is_refused_at_load_with_file_line_and_reason(tmp_path, old, new, match):
    """Compiled and evaluated once when it is loaded, before anything flies it."""
    assert old in _EXAMPLE_LAW
    text = _EXAMPLE_LAW.replace(old, new)
    # LINE: the line the change put there (the last of the new text)
    if "LINE" in match:
        match = match.replace("LINE", str(text.splitlines().index(new.rstrip("\n").splitlines()[-1]) + 1))
    if not laws.jit.JIT_ENABLED and "numba cannot" in match:  # plain Python: the same line, numpy's error
        match = match.split("numba cannot compile it")[0] + "it raises"
    path = _scenario_with(tmp_path, "./mylaw.py:PDConsensus", text)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(str(path))
    assert "pd-consensus" not in laws.LAWS  # nothing registered, nothing half-done


@pytest.mark.skipif(not laws.jit.JIT_ENABLED, reason="without numba nothing is compiled")
def test_a_law_function_that_is_not_compiled_is_refused(tmp_path):
    text = _EXAMPLE_LAW.replace("@njit\ndef exchange(", "def exchange(")
    path = _scenario_with(tmp_path, "./mylaw.py:PDConsensus", text)
    with pytest.raises(ScenarioError, match=r"mylaw.py:\d+: exchange, the law's exchange, is not compiled: decorate"):
        load_scenario(str(path))


def test_a_law_without_the_attitude_gains_is_told_which(tmp_path):
    text = _EXAMPLE_LAW
    for g in ("k_q", "k_omega", "k_beta"):
        start = text.index(f'        GainDecl("{g}"')
        text = text[:start] + text[text.index("\n", start) + 1:]
    path = _scenario_with(tmp_path, "./mylaw.py:PDConsensus", text)
    with pytest.raises(ScenarioError, match=r"returns a non-finite \w+ \(.*nan.*\) on the probe .*; k_q, k_omega, "
                                            r"k_beta are 0 there \(not declared\)"):
        load_scenario(str(path))
