"""Models given as Python callables against the core's built-in Duffing oscillator."""

from __future__ import annotations

import _thread
import threading
import time

import numpy as np
import pytest

import crank_inerter as ci

XI, ALPHA, F = 0.05, 0.1, 0.3
SOLVER = dict(omega_min=0.5, omega_max=2.5, harmonics=5, max_step=0.1)


def duffing_force(y, v, a):
    # The same arithmetic as the core's Duffing (alpha * y * y * y, 3 * alpha * y * y).
    return (ALPHA * y * y * y, 3.0 * ALPHA * y * y, 0.0, 0.0)


@pytest.fixture(scope="module")
def builtin():
    return ci.frequency_response(model=ci.Duffing(xi=XI, alpha=ALPHA, forcing=F), **SOLVER)


def assert_same_response(a, b, columns, tol=1e-10):
    assert len(a["branches"]) == len(b["branches"])
    for x, y in zip(a["branches"], b["branches"]):
        assert x["points"] == y["points"] and x["end_reason"] == y["end_reason"]
        for c in columns:
            np.testing.assert_allclose(x[c], y[c], rtol=tol, atol=tol, err_msg=c)
        np.testing.assert_array_equal(x["stable"], y["stable"])
        assert [e["kind"] for e in x["events"]] == [e["kind"] for e in y["events"]]
        for e, f in zip(x["events"], y["events"]):
            assert abs(e["omega"] - f["omega"]) <= tol * abs(e["omega"])


def test_builtin_duffing_has_its_two_folds(builtin):
    folds = [e for b in builtin["branches"] for e in b["events"] if e["kind"] == "fold"]
    assert len(folds) == 2, folds
    # Each is near a frequency of the single-harmonic relation at its amplitude (H = 5 adds
    # little for a cubic this weak).
    d = ci.Duffing(xi=XI, alpha=ALPHA, forcing=F)
    for e in folds:
        near = min(d.single_harmonic_frequencies(e["y_max"]), key=lambda w: abs(w - e["omega"]))
        assert near == pytest.approx(e["omega"], rel=2e-2)


def test_python_oscillator_equals_the_builtin_duffing(builtin):
    mine = ci.frequency_response(model=ci.Oscillator(duffing_force, xi=XI, forcing=F), **SOLVER)
    assert mine["outputs"] == builtin["outputs"]
    assert_same_response(mine, builtin, ["omega", "tr", "tr_h1", "y_max", "y_min"])


def test_python_system_of_one_dof_equals_the_builtin_duffing(builtin):
    def force(q, v, a):
        y = q[0]
        g, dg, _, _ = duffing_force(y, v[0], a[0])
        return [g], [[dg]], [[0.0]], [[0.0]]

    system = ci.System([[1.0]], [[2 * XI]], [[1.0]], force, forcing_cos=[F])
    mine = ci.frequency_response(model=system, **SOLVER)
    assert mine["dofs"] == ["y"] and mine["outputs"] == []
    assert_same_response(mine, builtin, ["omega", "y_max", "y_min"])


def test_shooting_on_a_python_oscillator_equals_the_builtin():
    kw = dict(SOLVER, method="shooting", omega_min=2.6, omega_max=2.8, max_step=0.2)
    kw.pop("harmonics")
    a = ci.frequency_response(model=ci.Duffing(xi=XI, alpha=ALPHA, forcing=F), **kw)
    b = ci.frequency_response(model=ci.Oscillator(duffing_force, xi=XI, forcing=F), **kw)
    assert_same_response(a, b, ["omega", "tr", "y_max", "y_min"])


def test_an_exception_in_the_callable_is_raised_as_it_is():
    def broken(y, v, a):
        raise ZeroDivisionError("my model broke")

    with pytest.raises(ZeroDivisionError, match="my model broke"):
        ci.frequency_response(model=ci.Oscillator(broken, xi=XI, forcing=F), **SOLVER)


def test_a_callable_returning_the_wrong_shape_is_a_value_error():
    system = ci.System([[1.0]], [[0.1]], [[1.0]], lambda q, v, a: ([0.0, 0.0], [[0.0]], [[0.0]], [[0.0]]), forcing_cos=[F])
    with pytest.raises(ValueError, match="`g` has 2 entries"):
        ci.frequency_response(model=system, **SOLVER)


def test_keys_of_the_builtin_isolator_do_not_apply_with_a_model():
    with pytest.raises(ValueError, match="`mu_in` does not apply with `model`"):
        ci.frequency_response(model=ci.Duffing(xi=XI, alpha=ALPHA, forcing=F), mu_in=0.3)


def test_bad_model_parameters_are_value_errors():
    with pytest.raises(ValueError, match="`xi`"):
        ci.Duffing(xi=-1.0, alpha=ALPHA, forcing=F)
    with pytest.raises(ValueError, match="`stiffness` has 1 entries"):
        ci.System(np.eye(2), np.eye(2), [[1.0]], duffing_force, forcing_cos=[1.0, 0.0])


def interrupt_after(seconds):
    timer = threading.Timer(seconds, _thread.interrupt_main)
    timer.start()
    return timer


def test_ctrl_c_stops_a_python_model_at_its_next_call():
    calls = []

    def slow(y, v, a):
        calls.append(1)
        time.sleep(1e-4)
        return duffing_force(y, v, a)

    timer = interrupt_after(0.5)
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        ci.frequency_response(model=ci.Oscillator(slow, xi=XI, forcing=F), omega_min=0.1, omega_max=50.0, harmonics=64, max_step=0.01)
    elapsed = time.monotonic() - t0
    timer.cancel()
    assert elapsed < 3.0, elapsed
    n = len(calls)
    time.sleep(0.3)
    assert len(calls) == n, "the model was still being called after the interrupt"


def test_progress_that_raises_stops_the_run():
    seen = []

    def progress(done, total):
        seen.append((done, total))
        raise RuntimeError("stop here")

    def slow(y, v, a):
        time.sleep(1e-4)
        return duffing_force(y, v, a)

    # The progress callable is called from the waiting thread; a model run reports no units, so
    # it is called once, at the first count seen (0 of 0).
    with pytest.raises(RuntimeError, match="stop here"):
        ci.frequency_response(model=ci.Oscillator(slow, xi=XI, forcing=F), progress=progress, omega_min=0.1, omega_max=50.0, harmonics=64)
    assert seen == [(0, 0)]



def test_switch_applies_to_a_model_and_adds_nothing_without_a_period_doubling():
    # The weakly hardening Duffing of this module has folds but no period doubling: switching,
    # by shooting or by HB, adds no branch.
    for kw in (dict(SOLVER, method="shooting", harmonics="auto"), SOLVER):
        plain = ci.frequency_response(model=ci.Duffing(xi=XI, alpha=ALPHA, forcing=F), **kw)
        switched = ci.frequency_response(
            model=ci.Duffing(xi=XI, alpha=ALPHA, forcing=F), switch=True, **kw
        )
        assert len(switched["branches"]) == len(plain["branches"])
        assert all(b.get("cycle", 1) == 1 for b in switched["branches"])
