"""AUTO-07p (the engine bifpy 0.3.0 vendors and builds) on the Fig. 15 crank isolator.

The equation file is isolator.f90 beside this script, written as AUTO-07p's demos write one: the
forced system made autonomous by a harmonic-oscillator pair, periodic orbits (IPS = 2) continued in
Omega = PAR(1) with the period PAR(11) free (THL{11: 0}), Floquet multipliers and LP/PD detection
(ISP = 2, ILP = 1), analytic Jacobian (JAC = 1), and a PVLS user function giving PAR(12) = max|y|
and PAR(13) = peak TR over the whole collocation polynomial; UZSTOP{12: 0.99} stops each branch at
the dead-point margin (located by AUTO like any user point). RL0/RL1 bound Omega to [0.1, 10].

It is compiled and linked exactly as bifpy's own native path does (gfortran, bifpy's main.o and
libbifpy.a) and run with a constants file (fort.2) in AUTO-07p's keyword format. bifpy's Python
callback path cannot run this file (its transpile=True path forbids PVLS, so no dead-point stop);
see README.md.

Usage: python auto_isolator.py --lib DIR --tag NAME [--fflags -O2] --ntst 20 --ntst 40 --dsmax 0.01
  DIR holds main.o and libbifpy.a (bifpy's installed _lib/, or an -O2 rebuild of its auto/).
"""
import argparse
import os
import pathlib
import shutil
import subprocess
import tempfile
import time

import isolator_model as m

HERE = pathlib.Path(__file__).resolve().parent

CONSTANTS = """\
e = 'isolator'
unames = {{1: 'y', 2: 'v', 3: 's', 4: 'c'}}
parnames = {{1: 'Omega', 11: 'T', 12: 'YMAX', 13: 'TR'}}
NDIM = 4, IPS = 2, IRS = 0, ILP = 1
ICP = [1, 11, 12, 13]
NTST = {ntst}, NCOL = {ncol}, IAD = 3, ISP = 2, ISW = 1, IPLT = 0, NBC = 0, NINT = 0
NMX = {nmx}, NPR = 100000, MXBF = 0, IID = 1, ITMX = 8, ITNW = 7, NWTN = 3, JAC = 1
EPSL = {eps}, EPSU = {eps}, EPSS = {epss}
DS = {ds}, DSMIN = 1e-7, DSMAX = {dsmax}, IADS = 1
NPAR = 13
THL = {{11: 0.0}}
RL0 = {omin}, RL1 = {omax}
UZSTOP = {{12: {ystop}}}
"""


def build(lib, fflags, work):
    """Compiles isolator.f90 and links it against lib/main.o and lib/libbifpy.a."""
    lib = pathlib.Path(lib)
    inc = lib / "include"
    if not inc.is_dir():
        inc = lib.parent / "include"
    obj = work / "isolator.o"
    exe = work / "isolator.exe"
    t0 = time.perf_counter()
    subprocess.run(["gfortran", *fflags, "-c", "-I", str(inc), "-o", str(obj), str(HERE / "isolator.f90")],
                   check=True)
    subprocess.run(["gfortran", "-o", str(exe), str(lib / "main.o"), str(obj), str(lib / "libbifpy.a")],
                   check=True)
    return exe, time.perf_counter() - t0


def parse_fort7(path):
    """Rows of fort.7 as dicts: br, pt, ty, lab, then the named columns of its header."""
    rows, names = [], None
    for line in open(path):
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "0":
            if len(tok) > 4 and tok[1] == "PT" and tok[2] == "TY":
                names, it = [], iter(tok[4:])
                for t in it:  # "MAX y" and the like are one column
                    names.append(t + " " + next(it) if t in ("MAX", "MIN", "INTEGRAL") else t)
            continue
        vals = [float(t.replace("D", "E")) for t in tok[4:]]
        r = dict(br=int(tok[0]), pt=int(tok[1]), ty=int(tok[2]), lab=int(tok[3]))
        r.update(zip(names, vals))
        rows.append(r)
    return rows


def run_branch(exe, omega0, ds, ntst, ncol, dsmax, eps, epss, nmx):
    d = pathlib.Path(tempfile.mkdtemp(prefix="auto-isolator-"))
    (d / "fort.2").write_text(CONSTANTS.format(ntst=ntst, ncol=ncol, nmx=nmx, eps=eps, epss=epss, ds=ds,
                                               dsmax=dsmax, omin=m.OMEGA_MIN, omax=m.OMEGA_MAX,
                                               ystop=m.Y_STOP))
    env = dict(os.environ, ISOLATOR_OMEGA0=repr(omega0), ISOLATOR_NTST=str(ntst), ISOLATOR_NCOL=str(ncol))
    p = subprocess.run([str(exe)], cwd=d, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"AUTO exited {p.returncode}: {p.stdout[-500:]} {p.stderr[-500:]}")
    rows = parse_fort7(d / "fort.7")
    shutil.rmtree(d)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lib", required=True)
    ap.add_argument("--tag", required=True)
    ap.add_argument("--fflags", default="", help="flags for the equation file, e.g. -O2")
    ap.add_argument("--ntst", type=int, action="append", required=True)
    ap.add_argument("--ncol", type=int, default=4)
    ap.add_argument("--dsmax", type=float, action="append", required=True)
    ap.add_argument("--eps", type=float, default=1e-10, help="EPSL = EPSU")
    ap.add_argument("--epss", type=float, default=1e-8)
    ap.add_argument("--nmx", type=int, default=20000)
    args = ap.parse_args()
    work = pathlib.Path(tempfile.mkdtemp(prefix="auto-build-"))
    exe, t_build = build(args.lib, args.fflags.split(), work)
    out = []
    for ntst in args.ntst:
        for dsmax in args.dsmax:
            t0 = time.perf_counter()
            low = run_branch(exe, m.OMEGA_MIN, 0.01, ntst, args.ncol, dsmax, args.eps, args.epss, args.nmx)
            high = run_branch(exe, m.OMEGA_MAX, -0.01, ntst, args.ncol, dsmax, args.eps, args.epss, args.nmx)
            wall = time.perf_counter() - t0
            allrows = low + high
            folds = [r["Omega"] for r in allrows if r["ty"] == 5]
            pds = [r["Omega"] for r in allrows if r["ty"] == 7]
            stable = [r for r in allrows if r["pt"] < 0]
            peak = max((r["TR"] for r in stable), default=None)
            fold = min(folds, key=lambda w: abs(w - m.REF_FOLD)) if folds else None
            pd = min(pds, key=lambda w: abs(w - m.REF_PD)) if pds else None
            ends = []
            for br in (low, high):
                last = br[-1]
                kind = {-4: "UZ(max|y|=0.99)", 9: "EP"}.get(last["ty"], f"TY={last['ty']}")
                ends.append(f"{kind} at {last['Omega']:.7f}")
            # where the stability changes along the high branch (PT sign), whatever AUTO labelled
            flips = [f"{a['Omega']:.6f}..{b['Omega']:.6f}" for a, b in zip(high, high[1:])
                     if (a["pt"] < 0) != (b["pt"] < 0)]
            notes = (f"NCOL={args.ncol} EPSL=EPSU={args.eps} EPSS={args.epss}; lib={args.tag}; "
                     f"equation file build {t_build:.2f} s not timed; LP labels={['%.10f' % f for f in folds]}; "
                     f"PD labels={['%.10f' % f for f in pds]}; branch ends: {'; '.join(ends)}; "
                     f"stability changes on the high branch between {flips}; "
                     f"peak TR = PVLS max over the collocation polynomial at stable points")
            if not pds:
                notes += "; PD NOT DETECTED (multiplier pair split on the negative axis within one step)"
            out.append(m.row("AUTO-07p (bifpy 0.3.0)", f"NTST={ntst} DSMAX={dsmax} {args.tag}", wall,
                             len(allrows), fold, pd, peak, True, notes))
            print(out[-1], flush=True)
    shutil.rmtree(work)
    m.emit(out, m.results_path())


if __name__ == "__main__":
    main()
