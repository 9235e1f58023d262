"""Python-call overhead for Fig. 15's crank response (BENCHMARKS.md).

Times, interleaved, `repeat` times each:
  core    FrcSpec::validate + run in Rust, in-process (crank_inerter._core._bench_frc), and
          apart from it the conversion of the result to dicts and numpy arrays;
  python  crank_inerter.frequency_response(...): kwargs -> spec, the run on its thread with
          the GIL released, the result as dicts and numpy arrays;
  cli     `crank frc --json` as a process (start-up, the run, JSON to a pipe), for the CLI's
          defaults only (it has no --max-step flag).
and prints medians and the overhead of the Python call over the core and over the CLI.

    CRANK_BIN=target/release/crank python bench/overhead.py [--repeat 15]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import time

import crank_inerter as ci
from crank_inerter import _core

CASES = {
    "crank frc defaults (max_step 0.2)": ({}, ["frc", "--json"]),
    "studies/fig15.toml crank curve (max_step 0.02)": ({"max_step": 0.02}, None),
}


def python_once(kw):
    t = time.perf_counter()
    ci.frequency_response(**kw)
    return time.perf_counter() - t


def cli_once(args):
    t = time.perf_counter()
    subprocess.run([os.environ["CRANK_BIN"], *args], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=15)
    n = ap.parse_args().repeat
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at start; Python {platform.python_version()}")
    print("| case | statistic | core (Rust, in-process) | Python call | overhead vs core | `crank frc --json` | Python vs CLI |")
    print("|---|---|---|---|---|---|---|")
    for name, (kw, cli_args) in CASES.items():
        core, conv, py, cli = [], [], [], []
        python_once(kw)  # warm-up (page cache, allocator)
        for _ in range(n):
            (run, convert), = _core._bench_frc(kw, 1)
            core.append(run)
            conv.append(convert)
            py.append(python_once(kw))
            if cli_args and os.environ.get("CRANK_BIN"):
                cli.append(cli_once(cli_args))
        for stat, f in (("min", min), ("median", statistics.median)):
            mc, mp = f(core), f(py)
            cells = [name, stat, f"{1e3 * mc:.1f} ms", f"{1e3 * mp:.1f} ms", f"{100 * (mp / mc - 1):+.1f} %"]
            if cli:
                ml = f(cli)
                cells += [f"{1e3 * ml:.1f} ms", f"{100 * (mp / ml - 1):+.1f} %"]
            else:
                cells += ["(no flag)", ""]
            print("| " + " | ".join(cells) + " |")
        print(f"conversion of the result alone: median {1e3 * statistics.median(conv):.2f} ms "
              f"({100 * statistics.median(conv) / statistics.median(core):.2f} % of the core's median)")
    print(f"{n} interleaved runs of each; load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
