"""The law registry: one declaration per law, ids derived from names, the dispatch generated from
the declarations (each id runs its own law; an unknown id runs none)."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from autopilot.control import attitude_sync as sync
from autopilot.control import laws
from autopilot.control.registry import REGISTRY, LawDecl, Registry, Var, dispatch_source, stable_law_id
from autopilot.control.tracking import exchange_none, thm4_1
from autopilot.control.types import AuxState, Estimate, Neighbours, Reference, make_gains


def test_the_documents_fourteen_laws_plus_the_baselines_are_declared_once_with_ids_from_their_names():
    assert set(laws.LAWS) == {"thm4.1", "thm4.2", "thm5.1", "thm5.2", "thm5.3", "classic", "thm6.1", "thm6.2",
                              "thm6.3", "thm6.4"}
    assert set(laws.SYNC_LAWS) == {"full3.3", "full3.8", "thm3.1", "cor3.1", "thm3.2", "thm3.3", "thm3.4", "thm3.5"}
    ids = [d.law_id for d in laws.ALL_LAWS.values()]
    assert len(set(ids)) == len(ids)
    for name, d in laws.ALL_LAWS.items():
        want = int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little") & 0x7FFFFFFF
        assert d.law_id == want == stable_law_id(name) and 0 < d.law_id < 2**31
        assert REGISTRY.by_law_id(d.law_id) is d and laws.law_spec(name) is d
    assert sync.LAW_THM3_2 == laws.SYNC_LAWS["thm3.2"].law_id  # Chapter 3's dispatch runs on the same ids
    with pytest.raises(ValueError, match="unknown law id 5"):
        REGISTRY.by_law_id(5)
    with pytest.raises(ValueError, match="unknown law 'thm9.9'; known laws: .*thm5.1"):
        laws.law_spec("thm9.9")


def law_inputs(rng):
    aux = AuxState(*(rng.standard_normal(3) for _ in AuxState._fields))
    q = rng.standard_normal(4)
    est = Estimate(rng.standard_normal(3), rng.standard_normal(3), q / np.linalg.norm(q), rng.standard_normal(3))
    ref = Reference(*(rng.standard_normal(3) for _ in range(5)))
    nb = Neighbours(np.array([1.0, 0.5]), rng.standard_normal((2, 3)), rng.standard_normal((2, 9)))
    gains = make_gains(**{g: 1.0 + rng.random() for g in ("k_p", "k_d", "k_v", "k_q", "k_omega", "k_beta", "k_psi",
                                                          "k_r", "l_p", "l_d", "l_v", "l_psi", "lam")})
    return aux, est, ref, nb, gains


def _flat(x) -> np.ndarray:
    if isinstance(x, tuple):
        return np.concatenate([_flat(v) for v in x]) if x else np.zeros(0)
    return np.atleast_1d(np.asarray(x, float)).ravel()


def test_each_id_dispatches_to_its_own_declared_functions(rng):
    aux, est, ref, nb, gains = law_inputs(rng)
    for d in laws.LAWS.values():
        direct = _flat(d.evaluate(aux, est, ref, nb, gains))
        via = _flat(laws.evaluate(d.law_id, aux, est, ref, nb, gains))
        np.testing.assert_array_equal(via, direct, err_msg=d.name)
        np.testing.assert_array_equal(_flat(laws.exchange_row(d.law_id, aux, est, ref, gains)),
                                      _flat(d.exchange(aux, est, ref, gains)), err_msg=d.name)
        assert laws.msg_dim(d.law_id) == d.msg_dim == len(laws.exchange(d.law_id, aux, est, ref, gains))


def test_an_unknown_id_runs_no_law(rng):
    aux, est, ref, nb, gains = law_inputs(rng)
    out = laws.evaluate(12345, aux, est, ref, nb, gains)
    assert math.isnan(out.thrust_n) and all(math.isnan(v) for v in out.torque_frd_nm)
    assert all(math.isnan(v) for v in laws.exchange_row(12345, aux, est, ref, gains))


def test_the_generated_dispatch_is_the_same_text_whatever_the_order_of_registration():
    decls = list(laws.LAWS.values())
    a, b = Registry(), Registry()
    for d in decls:
        a.register(d)
    for d in reversed(decls):
        b.register(d)
    assert dispatch_source(a.vtol()) == dispatch_source(b.vtol())


def test_a_bad_declaration_is_refused_with_the_reason():
    ok = {"evaluate": thm4_1, "exchange": exchange_none}
    with pytest.raises(ValueError, match="exchanges 12 floats, more than a packet row holds"):
        LawDecl("wide", "(1)", (Var("a", 6), Var("b", 6)), **ok)
    with pytest.raises(ValueError, match=r"\['speed'\] are not auxiliary states"):
        LawDecl("bad-aux", "(1)", aux_states=("speed",), **ok)
    with pytest.raises(ValueError, match="position states .* must be among its auxiliary states"):
        LawDecl("bad-pos", "(1)", aux_states=("theta",), position_states=("psi",), **ok)
    with pytest.raises(ValueError, match="delays 'sometimes'"):
        LawDecl("bad-delay", "(1)", delays="sometimes", **ok)
    with pytest.raises(ValueError, match="needs its evaluate and exchange"):
        LawDecl("no-code", "(1)")
    reg = Registry()
    reg.register(LawDecl("mine", "(1)", **ok))
    with pytest.raises(ValueError, match="declared twice"):
        reg.register(LawDecl("mine", "(1)", **ok))


def test_a_law_taken_out_again_leaves_the_documents_dispatch_as_it_was():
    original = laws.evaluate
    REGISTRY.register(LawDecl("tmp-law", "(1)", evaluate=thm4_1, exchange=exchange_none, formation=False))
    laws.refresh()
    assert laws.evaluate is not original and "tmp-law" in laws.LAWS
    REGISTRY.unregister("tmp-law")
    laws.refresh()
    assert laws.evaluate is original and "tmp-law" not in laws.LAWS  # the same compiled dispatcher
    with pytest.raises(ValueError, match="one of the document's"):
        REGISTRY.unregister("thm5.1")


def test_every_document_law_passes_the_probe_a_users_law_is_loaded_with():
    from autopilot.control.probe import probe
    from autopilot.scenario import builtin_names, load_scenario

    gains = {}  # the gains of a built-in formation of each law (the document's laws declare none yet)
    for name in builtin_names():
        scn = load_scenario(name)
        if not scn.rigid_body:
            gains.setdefault(scn.law.name, scn.vehicles[0].gains)
    gains["classic"] = gains["thm5.1"]  # (5.23), compared with Theorem 5.1 on its square
    assert set(gains) == set(laws.LAWS)
    for d in laws.LAWS.values():
        probe(d, gains[d.name])  # raises LawProbeError naming the file and line


def test_the_generated_packers_follow_the_types_fields(rng):
    """unpack_gains(pack_gains(g)) is g field by field; integrate_aux steps every AuxState field but
    memo by Euler and sets memo; unpack_aux reads row k as field k."""
    from autopilot.control.packed import AUX_ROWS, integrate_aux, pack_aux, pack_gains, unpack_aux, unpack_gains
    from autopilot.control.types import AuxState

    _, _, _, _, gains = law_inputs(rng)
    back = unpack_gains(pack_gains(gains), np.asarray(gains.inertia_kg_m2), np.asarray(gains.k_omega_axis))
    for f in type(gains)._fields:
        np.testing.assert_array_equal(np.asarray(getattr(back, f)), np.asarray(getattr(gains, f)), err_msg=f)
    aux = rng.standard_normal((AUX_ROWS, 3))
    assert [tuple(r) for r in aux] == [tuple(v) for v in unpack_aux(aux)]
    rate = AuxState(*(tuple(rng.standard_normal(3)) for _ in AuxState._fields))
    stepped = aux.copy()
    integrate_aux(stepped, rate, 0.01)
    for k, f in enumerate(AuxState._fields):
        want = np.asarray(getattr(rate, f)) if f == "memo" else aux[k] + 0.01 * np.asarray(getattr(rate, f))
        np.testing.assert_array_equal(stepped[k], want, err_msg=f)
    np.testing.assert_array_equal(pack_aux(unpack_aux(aux)), aux)


def test_every_document_law_declares_every_gain_its_code_reads():
    """The gains read by a VTOL law's two functions and every kernel they call (``gains.k_*`` in
    their sources; k_omega through k_omega_axis) are exactly its declared ones."""
    import inspect
    import re

    from autopilot.control import jit
    from autopilot.control.types import GAIN_NAMES

    for name, d in laws.LAWS.items():
        read = set()
        for fn in (d.evaluate, d.exchange):
            for f, _ in jit._walk(getattr(fn, "py_func", fn)):
                read |= set(re.findall(r"\bgains\.(\w+)", inspect.getsource(f)))
        read = {"k_omega" if g == "k_omega_axis" else g for g in read} & set(GAIN_NAMES)
        declared = {g.name for g in d.gains}
        assert read == declared, (name, "read, not declared:", sorted(read - declared),
                                  "declared, not read:", sorted(declared - read))


def test_chapter3_dispatch_is_generated_from_the_declarations_and_refuses_an_unknown_id():
    """evaluate_sync runs each rigid-body law's declared function; an id no law has gives NaN, never
    another law; the trait predicates follow the declared sync_traits."""
    from autopilot.control import attitude_sync as sync
    from autopilot.control.registry import SYNC_TRAITS

    for d in laws.SYNC_LAWS.values():
        for trait in SYNC_TRAITS:
            assert getattr(sync, trait)(d.law_id) == (trait in d.sync_traits), (d.name, trait)
    aux = sync.unpack_sync_aux(sync.initial_sync_aux())
    est = Estimate(np.zeros(3), np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.1, 0.0, 0.0]))
    ref = sync.AttitudeReference((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    nb = sync.SyncNeighbours(np.ones(1), np.ones(1), np.array([[0.0, 0.0, 0.0, 1.0]]),
                             np.zeros((1, sync.SYNC_MSG_DIM)))
    g = sync.SyncGains(np.diag([1.0, 1.0, 1.0]), 1.0, 1.0, 0.0, 1.0, 1.0, 1.0)
    for d in laws.SYNC_LAWS.values():
        via = sync.evaluate_sync(d.law_id, aux, est, ref, nb, g)
        direct = d.evaluate(aux, est, ref, nb, g)
        assert np.allclose(np.array(via.torque_frd_nm), np.array(direct.torque_frd_nm), equal_nan=True), d.name
    out = sync.evaluate_sync(12345, aux, est, ref, nb, g)
    assert all(math.isnan(v) for v in out.torque_frd_nm) and math.isnan(out.sync_error_rad)
