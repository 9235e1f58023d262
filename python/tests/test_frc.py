"""Frequency responses from Python against `crank frc --json` from the same core."""

from __future__ import annotations

import numpy as np
import pytest

import crank_inerter as ci
from conftest import close

SUMMARY_KEYS = ("end_reason", "end_message", "points", "harmonics", "abs_y_max", "peak", "peak_all", "events")


def summary_of(resp):
    """The part of a Python response that `crank frc --json` prints."""
    return {"branches": [{k: b[k] for k in SUMMARY_KEYS} for b in resp["branches"]]}


@pytest.fixture(scope="module")
def fig15():
    """Fig. 15's crank isolator, every key at its default (`crank frc`'s defaults too)."""
    return ci.frequency_response()


def test_fig15_fold_and_period_doubling_equal_the_cli(fig15, crank_json):
    cli = crank_json("frc")
    diffs = close(summary_of(fig15), cli, rel=1e-12)
    assert not diffs, "\n".join(diffs[:20])
    kinds = {e["kind"]: e for b in fig15["branches"] for e in b["events"]}
    assert {"fold", "period_doubling"} <= set(kinds), kinds.keys()
    # The events are located where the README's table says (a sanity check of the comparison,
    # not its reference: that is the CLI above).
    assert abs(kinds["fold"]["omega"] - 0.758519) < 1e-5
    assert abs(kinds["period_doubling"]["omega"] - 0.569724) < 1e-5


def test_columns_have_the_documented_shapes_and_dtypes(fig15):
    assert fig15["dofs"] == ["y"]
    assert fig15["outputs"][:2] == ["tr_peak", "tr_h1"]
    assert fig15["method"] == "hb"
    for b in fig15["branches"]:
        n = b["points"]
        assert n > 10
        for key in ["omega", "tr", "y_max", "y_min", "tail_share", *fig15["outputs"]]:
            assert b[key].dtype == np.float64 and b[key].shape == (n,), key
        assert b["stable"].dtype == np.bool_ and b["stable"].shape == (n,)
        assert b["point_harmonics"].dtype == np.float64 and b["point_harmonics"].shape == (n,)
        m = b["multipliers"]
        assert m.dtype == np.float64 and m.ndim == 3 and m.shape[0] == n and m.shape[2] == 2
        assert b["limit_gaps"].shape == (n, len(fig15["limits"]), 2)
        assert len(b["state"]) == n and all(s.dtype == np.float64 for s in b["state"])
        # The columns mean what they say: tr is the first output, stability is every
        # multiplier inside the unit circle, and the range is kept.
        np.testing.assert_array_equal(b["tr"], b["tr_peak"])
        modulus = np.hypot(m[..., 0], m[..., 1])
        np.testing.assert_array_equal(b["stable"], np.nanmax(modulus, axis=1) < 1.0)
        assert np.all(b["omega"] >= 0.1 - 1e-12) and np.all(b["omega"] <= 10.0 + 1e-12)
        assert np.all(b["y_max"] >= b["y_min"])


def test_shooting_in_phi_equals_the_cli(crank_json):
    # From 0.65: below, a strongly unstable branch creeps towards 0.6 for some 150 points (30 s
    # a run), where single shooting's residual stalls at the integration error.
    kw = dict(method="shooting", coordinate="phi", omega_min=0.65, omega_max=0.9)
    py = ci.frequency_response(**kw)
    cli = crank_json("frc", "--method", "shooting", "--coordinate", "phi", "--omega-min", "0.65", "--omega-max", "0.9")
    diffs = close(summary_of(py), cli)
    assert not diffs, "\n".join(diffs[:20])
    assert py["method"].startswith("shooting")
    assert all(len(b["motion"]) == b["points"] for b in py["branches"])


def test_base_excitation_and_a_system_file_equal_the_cli(crank_json, in_repo):
    py = ci.frequency_response(excitation="base", omega_min=0.5, omega_max=2.0)
    cli = crank_json("frc", "--excitation", "base", "--omega-min", "0.5", "--omega-max", "2")
    assert not close(summary_of(py), cli)
    system = "studies/systems/isolator.toml"
    py = ci.frequency_response(system=system, parameters={"mu_in": 0.4}, omega_min=0.5, omega_max=2.0)
    cli = crank_json("frc", "--system", system, "--mu-in", "0.4", "--omega-min", "0.5", "--omega-max", "2")
    diffs = close(summary_of(py), cli)
    assert not diffs, "\n".join(diffs[:20])


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"fe": -1.0}, "fe"),
        ({"xi": -1.0}, "xi"),
        ({"xb0_ratio": 20.0}, "xb0_ratio"),
        ({"omega_max": 0.05}, "omega_max"),
        ({"harmonics": 0}, "harmonics"),
        ({"mu_in": "lots"}, "mu_in"),
        ({"max_stp": 0.1}, "max_stp"),
        ({"starts": [{"omega": 0.7, "amplitud": 1.0}]}, "amplitud"),
        ({"starts": [{"omega": "x", "amplitude": 1.0}]}, "starts[0].omega"),
        ({"coordinate": "phi", "inerter": "classic"}, "coordinate"),
        ({"method": "euler"}, "method"),
        ({"parameters": {"mu_in": 1.0}}, "parameters"),
    ],
)
def test_a_bad_argument_is_a_value_error_naming_its_key(kwargs, key):
    with pytest.raises(ValueError) as e:
        ci.frequency_response(**kwargs)
    assert f"`{key}`" in str(e.value), str(e.value)


def test_a_missing_system_file_is_an_os_error():
    with pytest.raises(OSError) as e:
        ci.frequency_response(system="no/such/system.toml")
    assert "no/such/system.toml" in str(e.value)


def test_starts_as_tuples_are_starts_as_tables():
    kw = dict(omega_min=0.6, omega_max=0.9, harmonics=8)
    a = ci.frequency_response(starts=[(0.7, 0.5)], **kw)
    b = ci.frequency_response(starts=[{"omega": 0.7, "amplitude": 0.5, "sine": 0.0}], **kw)
    assert not close(summary_of(a), summary_of(b), rel=0.0)


def test_to_dataframe_has_a_row_per_point(fig15):
    pd = pytest.importorskip("pandas")
    df = ci.to_dataframe(fig15)
    assert isinstance(df, pd.DataFrame)
    assert len(df) == sum(b["points"] for b in fig15["branches"])
    assert {"branch", "omega", "tr", "stable", "y_max"} <= set(df.columns)
    np.testing.assert_array_equal(df[df.branch == 0].omega.to_numpy(), fig15["branches"][0]["omega"])


def test_ctrl_c_returns_at_once_from_a_builtin_response():
    """The core's frequency responses take no callback: the interrupt is raised at once and the
    run, left on its thread, finishes there (README: Interrupting)."""
    import _thread
    import threading
    import time

    timer = threading.Timer(0.2, _thread.interrupt_main)
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        ci.frequency_response(max_step=0.005)
    timer.cancel()
    assert time.monotonic() - t0 < 0.6


def test_a_run_releases_the_gil():
    """Another Python thread runs on while a response is computed."""
    import threading

    done = threading.Event()
    worker = threading.Thread(target=lambda: (ci.frequency_response(), done.set()))
    count = 0
    worker.start()
    while not done.is_set():
        count += 1
    worker.join()
    # About 0.3 s of the core and some 1.5 million counts here on the test machine; a thread
    # blocked on the GIL would count only the switch interval before the call (5 ms, ~20 000).
    assert count > 300_000, count
