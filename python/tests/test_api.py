"""The package's surface: the stubs' keys and defaults are the core's, every function documented."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import crank_inerter as ci

STUB = Path(ci.__file__).with_name("__init__.pyi")


def stub_functions():
    tree = ast.parse(STUB.read_text())
    return {f.name: f for f in tree.body if isinstance(f, ast.FunctionDef)}


def keyword_defaults(f: ast.FunctionDef):
    return {a.arg: ast.literal_eval(d) for a, d in zip(f.args.kwonlyargs, f.args.kw_defaults)}


def test_stub_of_frequency_response_lists_every_key_with_the_cores_default():
    got = keyword_defaults(stub_functions()["frequency_response"])
    for extra in ("model", "progress"):
        assert got.pop(extra) is None
    assert got == ci.defaults("frc")


def test_stub_of_sweep_lists_the_sweeps_and_the_isolators_keys_with_the_cores_defaults():
    got = keyword_defaults(stub_functions()["sweep"])
    assert got.pop("progress") is None
    frc = ci.defaults("frc")
    want = dict(ci.defaults("sweep"))
    for key in ci._SWEEP_MODEL_KEYS:
        want[key] = frc[key]
    assert got == want


def test_every_public_name_is_documented_and_in_the_stub():
    stubbed = set(stub_functions()) | {
        c.name for c in ast.parse(STUB.read_text()).body if isinstance(c, ast.ClassDef)
    }
    for name in ci.__all__:
        obj = getattr(ci, name)
        assert name in stubbed, name
        if inspect.isfunction(obj):
            assert obj.__doc__ and len(obj.__doc__) > 40, name


def test_solver_error_is_a_runtime_error():
    assert issubclass(ci.SolverError, RuntimeError)
