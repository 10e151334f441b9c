#!/usr/bin/env python3
"""Writes configs.txt: the joint states both model benchmarks (the Rust one,
host/examples/model_speed.rs, and Pinocchio's, arm_bench.cpp) cycle over,
for both arms.

Line 1 is Franka's ready pose; then 64 configurations drawn uniformly inside
the Panda's joint limits (host/robots/panda.urdf; the FR3's differ by a few
hundredths of a radian except joint 6's lower limit, and the timings do not
depend on where the states lie), with
velocities in [-1, 1] rad/s and accelerations in [-2, 2] rad/s^2. Each line
holds 21 numbers: q (7), v (7), a (7), printed so they read back exactly.
Standard library only; the committed file is what the benchmarks read.
"""
import math
import random

Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
READY = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]

rng = random.Random(14)
rows = [READY + [0.1, -0.2, 0.1, 0.3, -0.1, 0.2, 0.1] + [0.2] * 7]
for _ in range(64):
    q = [rng.uniform(lo, hi) for lo, hi in zip(Q_MIN, Q_MAX)]
    v = [rng.uniform(-1.0, 1.0) for _ in range(7)]
    a = [rng.uniform(-2.0, 2.0) for _ in range(7)]
    rows.append(q + v + a)

with open("configs.txt", "w") as f:
    f.write("# q[7] v[7] a[7]; line 1 is the ready pose, then 64 random states (gen_configs.py, seed 14)\n")
    for r in rows:
        f.write(" ".join(repr(x) for x in r) + "\n")
