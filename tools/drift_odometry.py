#!/usr/bin/env python3
"""Give a simulated run the Intel logs' drifting odometry, to map it as those logs are mapped.

Reads a CARMEN log with ROBOTLASER1 lines (`rfidbot convert RUN.mcap RUN.clf`, best from a run
made with `--perfect-odometry`, whose laser poses are then its true path), keeps every Nth
scan, and writes the scans again with odometry passed through the drifting odometry model of
../shared/tools/make_drift_log.py (Probabilistic Robotics' rot1/trans/rot2 model with a wheel
scale error, a turn scale error and a heading bias per metre; the defaults are that script's,
the Intel "hard" log's). The odometry is the laser's own path, so the laser sits at the
robot's centre in the output. `--truth` writes the laser's true path as a TUM trajectory, for
`rfidbot eval truth TRUTH.tum DIR/trajectory.tum`. Seeded: the same output every time.

usage: drift_odometry.py RUN.clf --every 20 --seed 1 --truth truth.tum > drift.clf
"""
import argparse
import math
import random
import sys


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def scans(path, every):
    """(the line's fields up to its laser pose, the laser pose, the timestamp) of every Nth scan."""
    n = 0
    with open(path) as f:
        for number, line in enumerate(f, 1):
            p = line.split()
            if not p or p[0] != 'ROBOTLASER1':
                continue
            n += 1
            if (n - 1) % every:
                continue
            try:
                count = int(p[8])
                rest = p[9 + count:]
                remissions = int(rest[0])
                tail = rest[1 + remissions:]
                pose = tuple(float(v) for v in tail[0:3])
                stamp = tail[11]
                float(stamp)
            except (IndexError, ValueError) as e:
                sys.exit(f'{path}:{number}: not a ROBOTLASER1 line as CARMEN writes it ({e})')
            yield p[:9 + count] + rest[:1 + remissions], pose, stamp


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('log', help='CARMEN log with ROBOTLASER1 lines')
    ap.add_argument('--every', type=int, default=1, help='keep every Nth scan (default 1)')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--trans-scale', type=float, default=1.02, help='odometry distance per true distance')
    ap.add_argument('--rot-scale', type=float, default=0.985, help='odometry turn per true turn')
    ap.add_argument('--rot-bias', type=float, default=0.004, help='odometry turn per metre, radians')
    ap.add_argument('--alpha', type=float, nargs=4, default=[0.02, 0.002, 0.02, 0.002],
                    help="the motion model's noise: rot from rot, rot from trans, trans from trans, trans from rot")
    ap.add_argument('--truth', help='write the true laser path here (TUM)')
    a = ap.parse_args()
    if a.every < 1:
        sys.exit('--every must be 1 or more')
    rng = random.Random(a.seed)
    a1, a2, a3, a4 = a.alpha
    truth = open(a.truth, 'w') if a.truth else None
    out = sys.stdout
    out.write(f'# {a.log}: every {a.every}th scan, drifting odometry (seed {a.seed}); poses are NOT ground truth\n')
    x = y = t = 0.0
    prev = None
    for head, pose, stamp in scans(a.log, a.every):
        if prev is not None:
            dx, dy = pose[0] - prev[0], pose[1] - prev[1]
            trans = math.hypot(dx, dy)
            rot1 = wrap(math.atan2(dy, dx) - prev[2]) if trans > 1e-3 else 0.0
            rot2 = wrap(pose[2] - prev[2] - rot1)
            r1 = rot1 * a.rot_scale + rng.gauss(0, math.sqrt(a1 * rot1**2 + a2 * trans**2))
            tr = trans * a.trans_scale + rng.gauss(0, math.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2)))
            r2 = rot2 * a.rot_scale + a.rot_bias * trans + rng.gauss(0, math.sqrt(a1 * rot2**2 + a2 * trans**2))
            x += tr * math.cos(t + r1)
            y += tr * math.sin(t + r1)
            t = wrap(t + r1 + r2)
        prev = pose
        out.write(f'ODOM {x:.6f} {y:.6f} {t:.6f} 0 0 0 {stamp} drift {stamp}\n')
        odom = f'{x:.6f} {y:.6f} {t:.6f}'
        out.write(' '.join(head) + f' {odom} {odom} 0 0 0 0 0 {stamp} drift {stamp}\n')
        if truth:
            truth.write(f'{stamp} {pose[0]} {pose[1]} 0 0 0 {math.sin(pose[2] / 2)} {math.cos(pose[2] / 2)}\n')
    if truth:
        truth.close()


if __name__ == '__main__':
    main()
