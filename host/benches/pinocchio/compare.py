#!/usr/bin/env python3
"""mocas's arm models against Pinocchio's C++, side by side, on both arms.

    python3 host/benches/pinocchio/compare.py [--rounds N] [--reps R] [--arm panda|fr3] [--cpu]

Builds host/examples/model_speed.rs (cargo, --release) and the two builds of
arm_bench.cpp (run.sh), then for each arm (both unless --arm) runs them in
turn on the same description file (host/robots/), N rounds, the order
swapped every round (mocas, Pinocchio; Pinocchio, mocas; ...). Each run
prints, per algorithm and joint-state set, the median ns per call over its R
batches of 20,000 calls; this script prints, per figure, the median of those
run medians over the rounds and their range (min-max), as a Markdown table.

With --cpu, each figure is the CPU time the operating system charged the
program instead of the wall clock, which preemption on a loaded machine
does not inflate: each program times one algorithm at a time, run with R
batches and with 1 batch in turn, and the difference in CPU time (user +
system, start-up, model loading and warm-up cancel out) divided by the
2 (R - 1) 20,000 calls the extra batches made is the time per call, over the
ready pose and the random states together; the median over N such pairs and
their range are printed.
Standard library only.
"""
import argparse
import os
import resource
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", "..", ".."))
IMPLS = [
    ("mocas", "mocas (Rust)"),
    ("pinocchio-lib", "Pinocchio C++, wheel library"),
    ("pinocchio-hdr", "Pinocchio C++, from headers"),
]
ALGOS = [("crba", "CRBA (mass matrix)"), ("rnea", "RNEA (inverse dynamics)"), ("jacobian", "TCP frame Jacobian")]
SETS = [("ready", "ready pose"), ("random", "64 random states")]


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit("%s failed (exit %d):\n%s" % (" ".join(cmd), p.returncode, p.stderr[-4000:]))
    return p.stdout


def cpu_seconds(cmd):
    """Runs cmd; returns the CPU time (user + system) it was charged."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    run(cmd)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


CALLS = 20000


def cpu_figures(programs, rounds, reps):
    """{(impl, algo, "both"): [ns per call, one per round]} from CPU time."""
    figures = {}
    for r in range(rounds):
        order = programs if r % 2 == 0 else list(reversed(programs))
        for algo, _ in ALGOS:
            for impl, cmd in order:
                long = cpu_seconds(cmd + [str(reps), algo])
                short = cpu_seconds(cmd + ["1", algo])
                ns = (long - short) * 1e9 / (2 * (reps - 1) * CALLS)
                figures.setdefault((impl, algo, "both"), []).append(ns)
    return figures


def parse(out, into):
    for line in out.splitlines():
        f = line.split()
        if len(f) != 6:
            sys.exit("unexpected benchmark line: %r" % line)
        try:
            median = float(f[3])
        except ValueError:
            sys.exit("unexpected benchmark line: %r" % line)
        into.setdefault((f[0], f[1], f[2]), []).append(median)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5, help="runs of each program (default 5)")
    ap.add_argument("--reps", type=int, default=15, help="timed batches per figure and run (default 15)")
    ap.add_argument("--arm", choices=["panda", "fr3"], help="one arm only (default both)")
    ap.add_argument("--cpu", action="store_true", help="CPU time charged, not the wall clock (see above)")
    args = ap.parse_args()
    if args.rounds < 1 or args.reps < 1 or (args.cpu and args.reps < 2):
        sys.exit("--rounds and --reps must be positive (--reps at least 2 with --cpu)")

    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    # The model needs none of the crate's features (ROS 2, the live view).
    run(["cargo", "build", "--release", "-q", "-p", "mocas-host", "--no-default-features", "--example", "model_speed"])
    run(["sh", os.path.join(HERE, "run.sh"), "--build"])
    for arm in [args.arm] if args.arm else ["panda", "fr3"]:
        mocas = [os.path.join(target, "release", "examples", "model_speed"), "--arm", arm]
        print("%s (host/robots/%s.urdf, to the TCP of the Franka Hand)" % (arm, arm))
        print()
        if args.cpu:
            bench = os.path.join(target, "pinocchio-bench")
            inputs = [arm, os.path.join(ROOT, "host", "robots", arm + ".urdf"), os.path.join(HERE, "configs.txt")]
            programs = [
                ("mocas", mocas),
                ("pinocchio-lib", [os.path.join(bench, "arm_bench_lib")] + inputs),
                ("pinocchio-hdr", [os.path.join(bench, "arm_bench_hdr")] + inputs),
            ]
            table(cpu_figures(programs, args.rounds, args.reps), [("both", "ready + 64 random")])
        else:
            pinocchio = ["sh", os.path.join(HERE, "run.sh"), "--arm", arm, str(args.reps)]
            figures = {}
            for r in range(args.rounds):
                for cmd in (mocas + [str(args.reps)], pinocchio) if r % 2 == 0 else (pinocchio, mocas + [str(args.reps)]):
                    parse(run(cmd), figures)
            table(figures, SETS)
        print()
    if args.cpu:
        print(
            "CPU time per call: median over %d rounds (order swapped every round) of each program's "
            "(%d batches - 1 batch) of 20,000 calls, each algorithm alone; [min-max] over the rounds"
            % (args.rounds, args.reps)
        )
    else:
        print(
            "median over %d runs of each program, in turn (order swapped every round), of each run's "
            "median over %d batches of 20,000 calls; [min-max] over the runs" % (args.rounds, args.reps)
        )


def table(figures, sets):
    def cell(impl, algo, s):
        v = figures.get((impl, algo, s))
        if not v:
            return None, "-"
        m = statistics.median(v)
        return m, "%.0f ns [%.0f-%.0f]" % (m, min(v), max(v))

    print("| figure | states | " + " | ".join(name for _, name in IMPLS) + " | mocas / fastest Pinocchio |")
    print("|---|---|" + "---|" * len(IMPLS) + "---|")
    for algo, aname in ALGOS:
        for s, sname in sets:
            cells = [cell(impl, algo, s) for impl, _ in IMPLS]
            pins = [m for (m, _), (impl, _) in zip(cells, IMPLS) if impl != "mocas" and m is not None]
            ratio = "%.2f" % (cells[0][0] / min(pins)) if cells[0][0] is not None and pins else "-"
            print("| %s | %s | %s | %s |" % (aname, sname, " | ".join(c for _, c in cells), ratio))


if __name__ == "__main__":
    main()
