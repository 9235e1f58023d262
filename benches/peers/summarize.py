"""Markdown table of results.csv with the errors against the reference values (README.md's table).

python3 benches/peers/summarize.py [results.csv]   (standard library only)
"""
import csv
import pathlib
import sys

REF_FOLD, REF_PD, REF_PEAK = 0.7585186564, 0.5697239294, 10.85343620
FOLD_TOL, PEAK_TOL = 1e-6, 1e-4  # fold absolute in Omega, stable peak TR relative


def err(v, ref, rel=False):
    if v == "":
        return None
    e = abs(float(v) - ref)
    return e / ref if rel else e


def fmt(e):
    return "-" if e is None else ("<1e-10" if e < 1e-10 else f"{e:.1e}")


def main():
    path = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).with_name("results.csv"))
    rows = list(csv.DictReader(open(path)))
    print("| tool | setting | time [s] | points | fold error | PD error | stable peak TR rel. error | stability | meets fold 1e-6 and peak 1e-4 |")
    print("|---|---|---|---|---|---|---|---|---|")
    best = {}
    for r in rows:
        ef, ep, et = err(r["fold_omega"], REF_FOLD), err(r["pd_omega"], REF_PD), err(r["peak_stable_tr"], REF_PEAK, True)
        ok = ef is not None and et is not None and ef <= FOLD_TOL and et <= PEAK_TOL
        t = float(r["wall_time_s"])
        if ok and (r["tool"] not in best or t < best[r["tool"]][0]):
            best[r["tool"]] = (t, r["setting"])
        print(f"| {r['tool']} | {r['setting']} | {t:.3f} | {r['points']} | {fmt(ef)} | {fmt(ep)} | {fmt(et)} | "
              f"{r['reports_stability']} | {'yes' if ok else 'no'} |")
    print()
    ours = best.get("crank (ours)")
    print("| tool | cheapest setting meeting both | time [s] | relative to ours |")
    print("|---|---|---|---|")
    for tool in dict.fromkeys(r["tool"] for r in rows):
        if tool in best:
            t, s = best[tool]
            rel = f"{t / ours[0]:.0f}x" if ours else "-"
            print(f"| {tool} | {s} | {t:.3f} | {rel} |")
        else:
            print(f"| {tool} | none | - | cannot (see notes) |")


if __name__ == "__main__":
    main()
