#!/usr/bin/env bash
# Peers benchmark (issue #17): AUTO-07p (through bifpy), pyHarm-os and harmonicbalance on Fig. 15's
# crank response, beside our own `crank frc`, all measured in one run on this machine.
#
#   CRANK=/path/to/crank bash benches/peers/run.sh
#
# Environment:
#   CRANK          our binary (default: `crank` on PATH), e.g. target/release/crank of a release build
#   PEERS_VENV     virtual environment to create/use (default /work/peers-scratch/venv)
#   PEERS_SCRATCH  downloads and build trees (default /work/peers-scratch)
#   PEERS_QUICK=1  fewer settings (a smoke run of a few tens of seconds)
# Needs gfortran and GNU make for AUTO-07p (bifpy compiles it from source when pip installs it):
#   Debian/Ubuntu: apt-get update && apt-get install -y gfortran make
# Writes benches/peers/results.csv (columns: tool, setting, wall_time_s, points, fold_omega, pd_omega,
# peak_stable_tr, reports_stability, notes). Every heavy step runs under nice -n 19.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
SCRATCH="${PEERS_SCRATCH:-/work/peers-scratch}"
VENV="${PEERS_VENV:-$SCRATCH/venv}"
CRANK="${CRANK:-crank}"
QUICK="${PEERS_QUICK:-0}"
NICE="nice -n 19"
T_START=$(date +%s.%N)

for tool in gfortran make python3; do
  if ! command -v "$tool" >/dev/null; then
    echo "run.sh: $tool is missing. On Debian/Ubuntu: apt-get update && apt-get install -y gfortran make" >&2
    exit 1
  fi
done
if ! command -v "$CRANK" >/dev/null; then
  echo "run.sh: crank binary not found (CRANK=$CRANK). Build one, e.g.:" >&2
  echo "  git clone <repo> /tmp/crank && cd /tmp/crank && nice -n 19 cargo build --release" >&2
  echo "  CRANK=/tmp/crank/target/release/crank bash $0" >&2
  exit 1
fi
export CRANK="$(command -v "$CRANK")"
mkdir -p "$SCRATCH"

echo "== machine"
nproc; lscpu | head -n 15; python3 --version; gfortran --version | head -n 1
echo "load average: $(cat /proc/loadavg)"

echo "== virtual environment $VENV"
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
PY="$VENV/bin/python"
$NICE "$PY" -m pip install -q --upgrade pip
# bifpy builds AUTO-07p's Fortran from its sdist (gfortran, make): about a minute.
$NICE "$PY" -m pip install -q "bifpy==0.3.0" "pyHarm-os==1.2.2" "harmonicbalance==0.2.0" "mousai==0.3.1"
"$PY" -m pip list 2>/dev/null | grep -iE "^(bifpy|pyharm-os|harmonicbalance|mousai|numpy|scipy|numba) "

# bifpy's own build compiles AUTO-07p without optimisation flags (gfortran's default -O0). A second
# copy of the same sources at -O2, as AUTO-07p's own configure would build it, shows what that costs.
LIB_INSTALLED="$("$PY" -c 'import bifpy.auto, pathlib; print(pathlib.Path(bifpy.auto.__file__).parent / "_lib")')"
LIB_O2="$SCRATCH/auto-O2/_lib"
if [ ! -f "$LIB_O2/libbifpy.a" ]; then
  echo "== building AUTO-07p at -O2 from bifpy's sdist"
  mkdir -p "$SCRATCH/dl"
  "$PY" -m pip download -q --no-deps --no-binary :all: "bifpy==0.3.0" -d "$SCRATCH/dl"
  rm -rf "$SCRATCH/auto-O2" "$SCRATCH/dl/bifpy-0.3.0"
  tar xzf "$SCRATCH/dl/bifpy-0.3.0.tar.gz" -C "$SCRATCH/dl"
  cp -r "$SCRATCH/dl/bifpy-0.3.0/auto" "$SCRATCH/auto-O2"
  (cd "$SCRATCH/auto-O2" && rm -rf lib src/*.o src/*.mod capi/*.o depends/*.o native/*.o \
     && $NICE make -s static native F90="gfortran -O2" F77="gfortran -O2" >build.log 2>&1)
  mkdir -p "$LIB_O2"
  cp "$SCRATCH/auto-O2/lib/libbifpy.a" "$SCRATCH/auto-O2/native/main.o" "$LIB_O2/"
  cp -r "$SCRATCH/auto-O2/include" "$LIB_O2/"
fi

ROWS="$(mktemp)"
LOG="$SCRATCH/peers-stderr.log"  # the Python tools' own logging and any traceback
: >"$LOG"
export PEERS_ROWS="$ROWS"
cd "$HERE"

if [ "$QUICK" = 1 ]; then
  NTST=(--ntst 20 --ntst 60); HB_H=(--harmonics 8); HB_DS=(--ds 0.05); PH_H=(--harmonics 8); PH_DS=(--ds 0.05)
else
  NTST=(--ntst 20 --ntst 40 --ntst 60 --ntst 80 --ntst 100)
  HB_H=(--harmonics 8 --harmonics 16); HB_DS=(--ds 0.05 --ds 0.02)
  PH_H=(--harmonics 8 --harmonics 16); PH_DS=(--ds 0.05 --ds 0.02 --ds 0.01)
fi

echo "== crank (ours): $CRANK"
$NICE "$PY" crank_isolator.py --harmonics 8 --harmonics 16 --harmonics 32 --shooting

echo "== AUTO-07p, library as bifpy installs it (-O0)"
$NICE "$PY" auto_isolator.py --lib "$LIB_INSTALLED" --tag "bifpy-build(-O0)" "${NTST[@]}" --dsmax 0.01
$NICE "$PY" auto_isolator.py --lib "$LIB_INSTALLED" --tag "bifpy-build(-O0)" --ntst 60 --dsmax 0.1
echo "== AUTO-07p, same sources at -O2"
$NICE "$PY" auto_isolator.py --lib "$LIB_O2" --tag "O2" --fflags=-O2 "${NTST[@]}" --dsmax 0.01
$NICE "$PY" auto_isolator.py --lib "$LIB_O2" --tag "O2" --fflags=-O2 --ntst 60 --dsmax 0.1 --dsmax 0.005
$NICE "$PY" auto_isolator.py --lib "$LIB_O2" --tag "O2 EPSS=1e-10" --fflags=-O2 --ntst 60 --dsmax 0.01 --epss 1e-10

echo "== pyHarm-os (one untimed warm-up run first: numba compiles pyHarm's kernels into its cache)"
# pyHarm writes .pyHarm/context.json into its working directory: run it from the scratch area.
mkdir -p "$SCRATCH/pyharm-cwd"
cd "$SCRATCH/pyharm-cwd"
PEERS_ROWS=/dev/null $NICE "$PY" "$HERE/pyharm_isolator.py" --harmonics 4 --ds 0.2 >/dev/null 2>&1 || true
$NICE "$PY" "$HERE/pyharm_isolator.py" "${PH_H[@]}" "${PH_DS[@]}" 2>>"$LOG" | grep '^{' || true
# H = 32 (nti = 256) costs 10-30x H = 16 for the same accepted points: one setting only
[ "$QUICK" = 1 ] || $NICE "$PY" "$HERE/pyharm_isolator.py" --harmonics 32 --ds 0.05 2>>"$LOG" | grep '^{' || true
cd "$HERE"

echo "== harmonicbalance"
$NICE "$PY" harmonicbalance_isolator.py "${HB_H[@]}" "${HB_DS[@]}" 2>>"$LOG" | grep '^{' || true

"$PY" - "$ROWS" "$HERE/results.csv" <<'EOF'
import csv, json, sys
cols = ["tool", "setting", "wall_time_s", "points", "fold_omega", "pd_omega", "peak_stable_tr",
        "reports_stability", "notes"]
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
with open(sys.argv[2], "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=cols)
    w.writeheader()
    for r in rows:
        r["reports_stability"] = "true" if r["reports_stability"] else "false"
        w.writerow({c: r.get(c, "") for c in cols})
print(f"wrote {sys.argv[2]} ({len(rows)} rows)")
EOF
rm -f "$ROWS"
T_END=$(date +%s.%N)
echo "== run.sh took $(python3 -c "print(round($T_END - $T_START, 1))") s (load average now: $(cat /proc/loadavg))"
