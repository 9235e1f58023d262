#!/usr/bin/env python3
"""Does any crank inerter within studies/design.toml's bounds keep a stable turning crank out
of the band? For each design of a grid over the bounds (r, m0, R at both ends and r = 19 mm;
l at its shortest and longest; x_B0 centred and offset by 0.9 r either way), the turning
family (one crank turn per forcing period) is traced by shooting in the crank angle with
`crank frc --coordinate phi --turns 1`, seeded by a uniform rotation at 0.8 or 0.5 of the
energy bound below (four phases each), and its stable range is set against the band and the
bound. A design whose shooting run takes longer than --timeout (a light flywheel: single
shooting of a stiff, strongly non-uniform turn) is reported as not traced, with why.

Energy bound: over one period of any periodic motion the force's work equals the damper's
dissipation. With Y1 the first harmonic of y, the work is at most pi f_e Y1 and the dissipation
at least pi c omega Y1^2, so omega <= f_e / (c Y1). A uniform turn has Y1 = r exactly (the rod's
term of x(phi) has only even harmonics), so the turning family ends near f_e / (2 pi c r) Hz.

    cargo build --release && python3 studies/turning_scan.py [--crank target/release/crank]
        [--out figures/turning_scan]

writes turning_scan.json (one record per design; frequencies in Hz, forces in N) and prints a
table. Standard library only.
"""
import argparse
import concurrent.futures
import csv
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile

# The isolator of studies/design.toml (SI) and its band.
M, K, XI, F_E = 134.22355555555555, 21195.73431425557, 0.02, 15.896800735691677
BAND_HZ = (0.2, 20.0)
F0 = math.sqrt(K / M) / (2 * math.pi)


def designs():
    """The grid: every combination within the bounds, l / r >= 3 and x_B0 in [40, 230] mm."""
    for r, m0, radius, length, offset in itertools.product(
        [0.008, 0.019, 0.030], [0.5, 2.5], [0.05, 0.14], ["shortest", "longest"], [-0.9, 0.0, 0.9]
    ):
        l = max(3 * r, 0.05) if length == "shortest" else 0.2
        x_b0 = l + offset * r
        if 0.04 <= x_b0 <= 0.23:
            yield dict(r=r, m0=m0, R=radius, l=l, x_b0=x_b0)


def trace(crank, d, timeout):
    """The turning family of design d: the rows of `crank frc`'s frc.csv, or why not."""
    r = d["r"]
    mu_in = d["m0"] * d["R"] ** 2 / 2 / (M * r * r)
    f_e = F_E / (K * r)
    bound = f_e / (2 * XI)
    args = ["--mu-in", repr(mu_in), "--l-ratio", repr(d["l"] / r), "--xb0-ratio", repr(d["x_b0"] / r), "--fe", repr(f_e)]
    for share, phi0 in itertools.product([0.8, 0.5], [0.0, math.pi / 2, math.pi, 3 * math.pi / 2]):
        with tempfile.TemporaryDirectory() as out:
            cmd = [crank, "frc", "--coordinate", "phi", "--turns", "1", "--method", "shooting", *args,
                   "--start", f"{share * bound!r}:{phi0!r}:1", "--out", out]
            try:
                run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
            except subprocess.TimeoutExpired:
                return mu_in, bound, None, f"a shooting run took over {timeout} s"
            path = os.path.join(out, "frc.csv")
            if run.returncode == 0 and os.path.exists(path):
                rows = list(csv.DictReader(open(path)))
                if rows:
                    return mu_in, bound, rows, None
    return mu_in, bound, None, "no seed converged"


def record(d, mu_in, bound, rows, why):
    rec = dict(design=d, mu_in=mu_in, energy_bound_hz=bound * F0, traced=rows is not None)
    if rows is None:
        rec["why_not"] = why
        return rec
    hz = [float(x["omega"]) * F0 for x in rows]
    stable = [(h, x) for h, x in zip(hz, rows) if x["stable"] == "true" and BAND_HZ[0] <= h <= BAND_HZ[1]]
    rec["traced_hz"] = [min(hz), max(hz)]
    rec["stable_in_band_hz"] = [min(h for h, _ in stable), max(h for h, _ in stable)] if stable else None
    rec["stable_max_tr"] = max((float(x["tr_peak"]) for _, x in stable), default=None)
    # The inerter force in N: the non-dimensional force times k r.
    rec["stable_max_force"] = max((float(x["inerter_force_peak"]) * K * d["r"] for _, x in stable), default=None)
    return rec


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--crank", default="target/release/crank")
    p.add_argument("--out", default="figures/turning_scan")
    p.add_argument("--timeout", type=float, default=30.0, help="seconds a shooting run may take")
    p.add_argument("--jobs", type=int, default=2, help="shooting runs at once")
    a = p.parse_args()
    grid = list(designs())
    with concurrent.futures.ThreadPoolExecutor(a.jobs) as pool:
        traced = list(pool.map(lambda d: trace(a.crank, d, a.timeout), grid))
    out = []
    for d, t in zip(grid, traced):
        rec = record(d, *t)
        out.append(rec)
        s = rec.get("stable_in_band_hz")
        print(f"r {1e3 * d['r']:4.0f} m0 {d['m0']:.1f} R {1e3 * d['R']:3.0f} l {1e3 * d['l']:4.0f} "
              f"x_B0-l {1e3 * (d['x_b0'] - d['l']):+5.1f} mm  bound {rec['energy_bound_hz']:.3f} Hz  "
              + (f"stable {s[0]:.3f}-{s[1]:.3f} Hz, TR {rec['stable_max_tr']:.1f}, {rec['stable_max_force']:.0f} N" if s
                 else ("no stable part in the band" if rec["traced"] else f"not traced: {rec['why_not']}")),
              flush=True)
    os.makedirs(a.out, exist_ok=True)
    tmp = os.path.join(a.out, "turning_scan.json.tmp")
    with open(tmp, "w") as f:
        json.dump(dict(band_hz=BAND_HZ, f0_hz=F0, designs=out), f, indent=1)
    os.replace(tmp, os.path.join(a.out, "turning_scan.json"))
    print(f"wrote {os.path.join(a.out, 'turning_scan.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
