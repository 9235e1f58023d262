"""Study files, design-space cells over Dask, sweeps, loops and identification from Python,
each against the `crank` command on the same input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import crank_inerter as ci
from conftest import DATA, close

SPACE = DATA / "design_space.toml"


def read_map(out: Path, name: str = "small_space"):
    """What a design-space run wrote: the cells CSV's text and the summary."""
    cells = (out / f"{name}_cells.csv").read_text()
    summary = json.loads((out / f"{name}_summary.json").read_text())
    return cells, summary


@pytest.fixture(scope="module")
def cli_map(crank, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_map")
    crank("study", str(SPACE), "--out", str(out))
    return read_map(out)


def test_cells_over_a_dask_cluster_equal_crank_study(cli_map, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cells = ci.design_space_cells(SPACE)
    assert cells == list(range(6))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            futures = client.map(ci.evaluate_cell, [str(SPACE)] * len(cells), cells)
            evaluated = client.gather(futures)
            workers = {w for w in client.scheduler_info()["workers"]}
    assert len(workers) == 2
    assert [c["index"] for c in evaluated] == cells
    assert any(c["peak_tr"] is not None for c in evaluated)
    written = ci.design_space_map(SPACE, evaluated, tmp_path)
    assert str(tmp_path / "small_space_cells.csv") in written
    cells_csv, summary = read_map(tmp_path)
    assert cells_csv == cli_map[0]
    assert not close(summary, cli_map[1], rel=0.0)


def test_study_from_python_equals_crank_study_and_reports_progress(cli_map, tmp_path):
    seen = []
    written = ci.study(SPACE, tmp_path, progress=lambda done, total: seen.append((done, total)))
    assert any(p.endswith("small_space_summary.json") for p in written)
    assert read_map(tmp_path) == cli_map
    assert seen and seen[-1] == (6, 6)
    assert all(t == 6 for _, t in seen) and [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_shards_merged_from_python_equal_the_whole_map(cli_map, tmp_path):
    for k in (1, 2):
        ci.study(SPACE, tmp_path, shard=(k, 2))
    ci.study(SPACE, tmp_path, merge=True)
    assert read_map(tmp_path) == cli_map


def test_a_cell_outside_the_grid_and_an_incomplete_map_are_value_errors(tmp_path):
    with pytest.raises(ValueError, match="`cell` = 6"):
        ci.evaluate_cell(SPACE, 6)
    with pytest.raises(ValueError, match="missing indices"):
        ci.design_space_map(SPACE, [], tmp_path)


def test_study_errors_name_the_file_and_key(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.toml"):
        ci.study(tmp_path / "nothing.toml", tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text(SPACE.read_text().replace("cells = 3", "cells = 1").replace('problem = "design.toml"', f'problem = "{DATA / "design.toml"}"'))
    with pytest.raises(ValueError, match=r"`x\.cells` = 1"):
        ci.study(bad, tmp_path)
    with pytest.raises(ValueError, match="design-space studies only"):
        ci.study(DATA / "design.toml", tmp_path, merge=True)


def test_optimise_takes_a_dict_and_names_a_bad_key():
    import tomllib

    spec = tomllib.loads((DATA / "design.toml").read_text())
    spec["bounds"]["r"] = "wide"
    with pytest.raises(ValueError, match=r"`bounds\.r`"):
        ci.optimise(spec)
    spec = tomllib.loads((DATA / "design.toml").read_text())
    del spec["limits"]
    with pytest.raises(ValueError, match="missing field `limits`"):
        ci.optimise(spec)


def test_sweep_equals_crank_sweep(crank_json):
    py = ci.sweep(omega_min=0.7, omega_max=0.8, omega_step=0.005)
    cli = crank_json("sweep", "--omega-min", "0.7", "--omega-max", "0.8", "--omega-step", "0.005")
    pts = py["points"]
    n = len(cli["points"])
    assert n == 21
    for key in ["omega", "tr", "y_max", "y_min", "q0", "dq0"]:
        assert pts[key].dtype == np.float64 and pts[key].shape == (n,)
        np.testing.assert_allclose(pts[key], [p[key] for p in cli["points"]], rtol=1e-12, atol=0, err_msg=key)
    for key in ["periods", "period", "turns", "dead_point_crossings"]:
        assert pts[key].dtype == np.int64
        np.testing.assert_array_equal(pts[key], [p[key] for p in cli["points"]], err_msg=key)
    assert pts["motion"] == [p["motion"] for p in cli["points"]]
    assert not close(py["jumps"], cli["jumps"]) and py["end"] == cli["end"]
    assert len(py["jumps"]) == 1 and 0.75 <= py["jumps"][0]["omega_from"] <= 0.76


def test_sweep_rejects_a_frequency_response_key():
    with pytest.raises(ValueError, match="`harmonics` does not apply to a sweep"):
        ci.sweep(harmonics=3)
    with pytest.raises(ValueError, match="`omega_step`"):
        ci.sweep(omega_step=-0.1)


def test_loops_then_identify_from_arrays_equal_crank_identify(crank_json, tmp_path):
    spec = {
        "samples_per_cycle": 400,
        "devices": {
            "d": {
                "geometry": {"r": 0.015, "l": 0.100, "x_b0": 0.0995},
                "flywheel_mass": 1.787,
                "flywheel_radius": 0.130,
                "crankshaft_inertia": 2.09985e-3,
                "friction": 24.2,
            }
        },
        "figures": [{"kind": "test", "name": "t12", "device": "d", "amplitude": 0.012, "frequency": 2.0}],
    }
    written = ci.loops(spec, tmp_path)
    csv = next(p for p in written if p.endswith(".csv"))
    data = np.genfromtxt(csv, delimiter=",", names=True)
    t, x, f = data["t_s"], data["x_mm"] * 1e-3, data["total_n"]
    # One simulated cycle: the differentiation window is given (a sixteenth of it).
    device = dict(r=0.015, l=0.1, flywheel_mass=1.787, flywheel_radius=0.13, half_window=25)
    fit = ci.identify(t, x, f, **device)
    table = tmp_path / "test.csv"
    table.write_text("t,x,f\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in zip(t.tolist(), x.tolist(), f.tolist())))
    args = ["--r", "0.015", "--l", "0.1", "--flywheel-mass", "1.787", "--flywheel-radius", "0.13", "--half-window", "25"]
    cli = crank_json("identify", str(table), *args)
    assert not close(fit, cli, rel=1e-12)
    assert abs(fit["x_b0"] - 0.0995) < 1e-4 and abs(fit["friction"] - 24.2) < 1.0
    with pytest.raises(ValueError, match=r"`x` has 3 samples"):
        ci.identify(t, x[:3], f, **device)
    with pytest.raises(ValueError, match=r"`t`\[1\]"):
        ci.identify(np.zeros_like(t), x, f, **device)
    with pytest.raises(ci.SolverError):
        ci.identify(t, x, -f, **device)


def test_optimise_reports_progress_and_returns_the_least_violating_design_when_nothing_is_feasible(tmp_path):
    # One start of the multi-start optimiser does not reach a feasible design for this problem
    # (studies/design.toml uses ten): an outcome, not an error. The summary says so, holds the
    # least-violating design with the limit it breaks, and every file is written.
    seen = []
    s = ci.optimise(DATA / "design.toml", tmp_path, progress=lambda d, t: seen.append((d, t)))
    assert seen and all(t == seen[0][1] > 0 for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1][0] > 0
    assert s["feasible"] is False and s["optimum"]["feasible"] is False
    assert s["optimum"]["max_violation"] > 0 and s["optimum"]["worst_limit"]
    assert s["design"] == s["starts"][0]["end"]
    assert sorted(Path(p).name for p in s["written"]) == sorted(p.name for p in tmp_path.iterdir())
    assert (tmp_path / "summary.json").exists()
