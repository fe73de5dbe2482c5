#!/usr/bin/env python3
"""A/B timing of two builds of panconvert on the same command.

Runs COMMAND once per side to warm the page cache, then alternates the two
binaries (A B B A A B ...: the order flips each round so that neither side
always runs right after the other's burst of writes) and reports, per side,
the median and the minimum of the wall time and of the CPU time (user + sys
of the child and its threads, from wait4). CPU time is what the speed bars
are stated in: on a 2-core machine it does not depend on how well the other
core is used.

COMMAND is given after `--`; `{bin}` stands for the binary and `{out}` for a
fresh output folder (created under --work-dir, removed after each run).

  scripts/ab_compare.py --a build-a/tools/panconvert --b build/tools/panconvert \
      --runs 5 -- {bin} crestereo --root /tmp/tree --out {out}
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


def run_once(argv, out):
    start = time.perf_counter()
    child = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    stderr = child.stderr.read().decode(errors="replace")
    child.stderr.close()
    shutil.rmtree(out, ignore_errors=True)
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        sys.exit(f"ab_compare: {' '.join(argv)} exited {code}:\n{stderr}")
    return wall, usage.ru_utime + usage.ru_stime


def summary(times):
    walls = [t[0] for t in times]
    cpus = [t[1] for t in times]
    return {
        "wall_median_s": statistics.median(walls),
        "wall_min_s": min(walls),
        "cpu_median_s": statistics.median(cpus),
        "cpu_min_s": min(cpus),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--a", required=True, help="binary A (the reference)")
    parser.add_argument("--b", required=True, help="binary B (the candidate)")
    parser.add_argument("--runs", type=int, default=5, help="timed runs per side")
    parser.add_argument("--work-dir", default=tempfile.gettempdir())
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command or "{bin}" not in " ".join(command):
        parser.error("give the command after --, with {bin} for the binary")
    if args.runs < 1:
        parser.error("--runs must be at least 1")

    work = tempfile.mkdtemp(prefix="ab_compare_", dir=args.work_dir)
    try:
        def argv_for(binary, index):
            out = os.path.join(work, f"out{index}")
            return [w.replace("{bin}", binary).replace("{out}", out) for w in command], out

        sides = {"a": args.a, "b": args.b}
        times = {"a": [], "b": []}
        for name, binary in sides.items():
            run_once(*argv_for(binary, 0))  # warm-up, not timed
        for round_index in range(args.runs):
            order = ["a", "b"] if round_index % 2 == 0 else ["b", "a"]
            for name in order:
                times[name].append(run_once(*argv_for(sides[name], round_index + 1)))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    result = {name: summary(t) for name, t in times.items()}
    for key in ("wall_median_s", "cpu_median_s"):
        result["b_over_a_" + key.replace("_s", "")] = result["b"][key] / result["a"][key]
    if args.json:
        print(json.dumps(result, sort_keys=True))
        return
    for name in ("a", "b"):
        s = result[name]
        print(f"{name}: wall median {s['wall_median_s']:.3f} s (min {s['wall_min_s']:.3f}), "
              f"cpu median {s['cpu_median_s']:.3f} s (min {s['cpu_min_s']:.3f}) "
              f"over {args.runs} runs: {sides[name]}")
    print(f"b/a: wall {result['b_over_a_wall_median']:.3f}, "
          f"cpu {result['b_over_a_cpu_median']:.3f}")


if __name__ == "__main__":
    main()
