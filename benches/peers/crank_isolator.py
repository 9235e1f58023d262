"""Our own solver's rows: the `crank` binary (path in $CRANK, default `crank` on PATH), timed as a
whole process (start-up, both branches, events, stability, JSON), so that its rows are measured in
the same run, on the same machine, as the peers'.

Usage: python crank_isolator.py --harmonics 8 --harmonics 16 --harmonics 32 --shooting
"""
import argparse
import json
import os
import shutil
import subprocess
import time

import isolator_model as m


def run(crank, extra):
    cmd = [crank, "frc", "--json", *extra]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}: {p.stderr[-500:]}")
    return json.loads(p.stdout), wall


def to_row(label, summary, wall):
    branches = summary["branches"]
    events = [e for b in branches for e in b["events"]]
    folds = [e["omega"] for e in events if e["kind"] == "fold"]
    pds = [e["omega"] for e in events if e["kind"] == "period_doubling"]
    peak = max((b["peak"]["tr"] for b in branches if b.get("peak")), default=None)
    ends = [f"{b['end_reason']} at {e['omega']:.7f}" for b in branches for e in b["events"]
            if e["kind"] == "dead_point"]
    harm = [b.get("harmonics") for b in branches if b.get("harmonics")]
    notes = (f"whole process timed; branches={len(branches)}; " + (f"harmonics={harm}; " if harm else "") +
             f"dead points located: {'; '.join(ends)}")
    fold = min(folds, key=lambda w: abs(w - m.REF_FOLD)) if folds else None
    pd = min(pds, key=lambda w: abs(w - m.REF_PD)) if pds else None
    return m.row("crank (ours)", label, wall, sum(b["points"] for b in branches), fold, pd, peak, True, notes)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--harmonics", action="append", default=[])
    ap.add_argument("--shooting", action="store_true")
    ap.add_argument("--repeat", type=int, default=3, help="runs per setting; the median time is kept")
    args = ap.parse_args()
    crank = os.environ.get("CRANK", "crank")
    if shutil.which(crank) is None:
        raise SystemExit(f"crank binary not found: CRANK={crank}")
    settings = [(f"HB H={h}", ["--harmonics", str(h)]) for h in args.harmonics]
    if args.shooting:
        settings.append(("shooting (default tolerances)", ["--method", "shooting"]))
    rows = []
    for label, extra in settings:
        walls = []
        for _ in range(args.repeat):
            summary, wall = run(crank, extra)
            walls.append(wall)
        walls.sort()
        r = to_row(label, summary, walls[len(walls) // 2])
        r["notes"] += f"; median of {args.repeat} runs (min {walls[0]:.4f} s)"
        rows.append(r)
        print(r, flush=True)
    m.emit(rows, m.results_path())


if __name__ == "__main__":
    main()
