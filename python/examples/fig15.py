"""Fig. 15 from Python: the force transmissibility of the isolator without inerter, with a
classic inerter and with the crank inerter (mu_in = 0.5, xi = 0.02, L = X_B0 = 10, F_e = 0.05),
the curves of studies/fig15.toml. Draws fig15_python.png with matplotlib if it is installed,
else prints each branch's events.

    python python/examples/fig15.py [--out fig15_python.png]
"""

from __future__ import annotations

import argparse

import numpy as np

import crank_inerter as ci

CURVES = {
    "crank inerter": dict(inerter="crank", max_step=0.02),
    "classic inerter": dict(inerter="classic", harmonics=3, max_step=0.02),
    "uncontrolled": dict(inerter="none", harmonics=3, max_step=0.02),
}
MARKERS = {"fold": "o", "period_doubling": "^", "dead_point": "s", "neimark_sacker": "D"}


def runs(b):
    """Index ranges of equal stability along a branch (sharing their end points)."""
    s = b["stable"]
    cut = np.flatnonzero(s[1:] != s[:-1]) + 1
    edges = [0, *cut.tolist(), len(s)]
    return [(max(a - 1, 0), c, bool(s[a])) for a, c in zip(edges[:-1], edges[1:])]


def plot(responses, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (full, zoom) = plt.subplots(1, 2, figsize=(13, 5))
    for k, (label, r) in enumerate(responses.items()):
        colour = f"C{k}"
        for b in r["branches"]:
            for a, c, stable in runs(b):
                for ax in (full, zoom):
                    ax.plot(b["omega"][a:c], b["tr"][a:c], colour, ls="-" if stable else "--", lw=1.2)
            for e in b["events"]:
                for ax in (full, zoom):
                    ax.plot(e["omega"], e["tr"], MARKERS.get(e["kind"], "x"), color=colour, ms=6)
        full.plot([], [], colour, label=label)
    full.set(xscale="log", yscale="log", xlabel="Omega", ylabel="TR = max|F_T| / F_e", title="(a) force transmissibility")
    zoom.set(xlim=(0.45, 1.25), xlabel="Omega", ylabel="TR", title="(b) resonance: o fold, ^ period doubling, s dead-point margin")
    full.legend()
    fig.suptitle("Fig. 15 from Python (dashed: unstable)")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def report(responses):
    for label, r in responses.items():
        print(f"{label}:")
        for i, b in enumerate(r["branches"]):
            print(f"  branch {i}: {b['points']} points, H = {b['harmonics']}, ends at {b['end_reason']}")
            for e in b["events"]:
                print(f"    {e['kind']:>16} at Omega = {e['omega']:.10f}, TR = {e['tr']:.6f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="fig15_python.png")
    args = parser.parse_args()
    responses = {label: ci.frequency_response(label=label, **kw) for label, kw in CURVES.items()}
    report(responses)
    try:
        plot(responses, args.out)
    except ImportError:
        print("(matplotlib is not installed: pip install matplotlib to draw the figure)")


if __name__ == "__main__":
    main()
