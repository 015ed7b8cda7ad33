#!/usr/bin/env python3
"""The simulated SLAM runs of docs/BENCHMARKS.md: make their logs, map them with a build of
rfidbot, and compare two builds run by run.

    slam_suite.py logs DIR                 simulate the logs into DIR (those not there yet)
    slam_suite.py run DIR TAG [--more] [--office]
                                           map every run, score it against its log's ground
                                           truth (`rfidbot eval truth`): DIR/TAG.tsv
    slam_suite.py compare DIR A B          sums by world and cadence, the geometric mean of
                                           the ratios B/A, the runs worse and better by 1 %

The 71 runs: hall-ring seeds 1-10, ring-420m (SICK LMS 200) seeds 1-4 and seeds 1-2 with the
odometry turned 7 degrees, each thinned to a scan every 1, 2 and 3 s (`rfidbot map --every`);
hospital seeds 1-2 and seed-test3 seeds 1-4 every 2 and 3 s; eleven logs at their full rate.
`--more` adds 95: hall-ring's seeds thinned from other offsets (`--every-offset`: every 1 s
from 0.25, 0.5 and 0.75 s, every 2 s from 0.5, 1 and 1.5 s, every 3 s from 1 and 2 s),
seed-test3 seeds 2-8 at the full rate and seeds 1-8 every 0.2 s. A sparse run can move by a
factor of two with a change that leaves the method the same, so one offset's sum says little:
compare by the geometric mean and the counts, over the runs with `--more`.

`--office` adds 72 runs of a world none of the method was tuned on (office-grid, from the
thirty-fifth session): seeds 1-6 with the odometry's drift x1, x2 and x3
(`rfidbot sim office-grid --seed N --odometry-drift F`), each at its full rate and every 1, 2
and 3 s.

Everything is seeded: the same build gives the same figures. `--rfidbot BIN` picks the build
(default target/release/rfidbot, from the repository root), `--jobs N` how many runs at once
(default 2). Exit status 1 if a run failed (it is in the table as "failed").
"""
import argparse
import concurrent.futures
import math
import os
import re
import subprocess
import sys
import time

HALL = [f"hall{s}" for s in range(1, 11)]
RING = [f"ring{s}" for s in range(1, 5)] + ["ring1_t7", "ring2_t7"]
ST3 = [f"st3_{s}" for s in range(1, 9)]
OFFICE = [f"office{s}_x{f}" for s in range(1, 7) for f in (1, 2, 3)]


def simulation(name):
    """The `rfidbot sim` arguments of log `name`."""
    m = re.fullmatch(r"(hall|ring|hospital|st3_|office)(\d+)(_t7)?(?:_x(\d+))?", name)
    world = {"hall": ["hall-ring"], "ring": ["ring-420m", "--laser", "sick-lms200"],
             "hospital": ["hospital"], "st3_": ["seed-test3"], "office": ["office-grid"]}[m.group(1)]
    return (world + ["--seed", m.group(2)] + (["--odometry-turn", "7"] if m.group(3) else [])
            + (["--odometry-drift", m.group(4)] if m.group(4) else []))


LOGS = HALL + ["hall1_t7", "hall2_t7"] + RING + ["hospital1", "hospital2"] + ST3 + ["st3_1_t7"] + OFFICE


def runs(more, office=False):
    """(log, every, offset) of every run; every 0 is the log at its full rate."""
    out = [(log, e, 0.0) for log in RING + HALL for e in (1, 2, 3)]
    out += [(log, e, 0.0) for log in ["hospital1", "hospital2"] + ST3[:4] for e in (2, 3)]
    out += [(log, 0, 0.0) for log in ["hall1", "hall2", "hall3", "hall1_t7", "hall2_t7", "ring1",
                                      "ring4", "ring1_t7", "hospital1", "st3_1", "st3_1_t7"]]
    if more:
        offsets = [(1, 0.25), (1, 0.5), (1, 0.75), (2, 0.5), (2, 1.0), (2, 1.5), (3, 1.0), (3, 2.0)]
        out += [(log, e, o) for log in HALL for e, o in offsets]
        out += [(log, 0, 0.0) for log in ST3[1:]] + [(log, 0.2, 0.0) for log in ST3]
    if office:
        out += [(log, e, 0.0) for log in OFFICE for e in (0, 1, 2, 3)]
    return out


def run_id(log, every, offset):
    return log if every == 0 else f"{log}@{every:g}+{offset:g}"


def family(log):
    """The world of log `log`."""
    return simulation(log)[0]


def make_logs(args):
    os.makedirs(args.dir, exist_ok=True)
    for i, name in enumerate(LOGS, 1):
        path = os.path.join(args.dir, name + ".mcap")
        if os.path.exists(path):
            continue
        print(f"[{i}/{len(LOGS)}] rfidbot sim {' '.join(simulation(name))} -o {path}", flush=True)
        done = subprocess.run([args.rfidbot, "sim", *simulation(name), "-q", "-o", path + ".part"],
                              stdout=subprocess.DEVNULL)
        if done.returncode != 0:
            sys.exit(f"slam_suite: simulating {name} failed (exit {done.returncode})")
        os.replace(path + ".part", path)


def map_one(args, log, every, offset):
    """ATE RMSE (m) of one run, or None, and the mapping's wall time (s)."""
    rid = run_id(log, every, offset)
    out = os.path.join(args.dir, args.tag, rid)
    mcap = os.path.join(args.dir, log + ".mcap")
    cmd = [args.rfidbot, "map", mcap, "-o", out, "-q"]
    if every:
        cmd += ["--every", f"{every:g}", "--every-offset", f"{offset:g}"]
    start = time.monotonic()
    mapped = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.monotonic() - start
    if mapped.returncode != 0:
        return None, seconds, mapped.stderr.strip().splitlines()[-1:]
    scored = subprocess.run([args.rfidbot, "eval", "truth", mcap, os.path.join(out, "trajectory.tum")],
                            capture_output=True, text=True)
    ate = re.search(r"ATE RMSE ([0-9.]+) m", scored.stdout)
    if scored.returncode != 0 or not ate:
        return None, seconds, scored.stderr.strip().splitlines()[-1:]
    return float(ate.group(1)), seconds, []


def run_all(args):
    todo = runs(args.more, args.office)
    needed = sorted({log for log, _, _ in todo})
    missing = [log for log in needed if not os.path.exists(os.path.join(args.dir, log + ".mcap"))]
    if missing:
        sys.exit(f"slam_suite: {len(missing)} logs missing in {args.dir} (first {missing[0]}): "
                 f"run `slam_suite.py logs {args.dir}` first")
    rows, failed = {}, 0
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(map_one, args, *r): r for r in todo}
        for n, f in enumerate(concurrent.futures.as_completed(futures), 1):
            log, every, offset = futures[f]
            ate, seconds, why = f.result()
            rid = run_id(log, every, offset)
            rows[rid] = (family(log), "dense" if every == 0 else f"every {every:g} s", ate, seconds)
            shown = f"{ate:.4f} m" if ate is not None else "failed: " + " ".join(why)
            print(f"[{n}/{len(todo)}] {rid}: {shown} ({seconds:.1f} s)", flush=True)
            failed += ate is None
    path = os.path.join(args.dir, args.tag + ".tsv")
    with open(path, "w") as f:
        f.write("run\tworld\tcadence\tate_rmse_m\tseconds\n")
        for rid, (fam, cadence, ate, seconds) in sorted(rows.items()):
            f.write(f"{rid}\t{fam}\t{cadence}\t{'failed' if ate is None else f'{ate:.4f}'}\t{seconds:.2f}\n")
    total = sum(r[2] for r in rows.values() if r[2] is not None)
    print(f"wrote {path}: {len(rows)} runs, ATE RMSE summed {total:.2f} m, {failed} failed")
    return 1 if failed else 0


def load(path):
    if not os.path.exists(path):
        sys.exit(f"slam_suite: no table {path}: make it with `slam_suite.py run`")
    rows = {}
    with open(path) as f:
        next(f)
        for number, line in enumerate(f, 2):
            p = line.rstrip("\n").split("\t")
            if len(p) != 5:
                sys.exit(f"slam_suite: {path}:{number}: expected 5 tab-separated fields, got {len(p)}")
            if p[3] != "failed":
                rows[p[0]] = (p[1], p[2], float(p[3]))
    return rows


def compare(args):
    a = load(os.path.join(args.dir, args.a + ".tsv"))
    b = load(os.path.join(args.dir, args.b + ".tsv"))
    both = sorted(set(a) & set(b))
    if not both:
        sys.exit("slam_suite: the two tables share no run")
    groups = {}
    for rid in both:
        groups.setdefault((a[rid][0], a[rid][1]), []).append(rid)
    print(f"{'world':12} {'cadence':12} {'runs':>4} {args.a:>10} {args.b:>10} {'geo. mean':>9} worse better")

    def line(name, cadence, rids):
        ratios = [math.log(b[r][2] / a[r][2]) for r in rids if a[r][2] > 0 and b[r][2] > 0]
        gm = math.exp(sum(ratios) / len(ratios)) if ratios else float("nan")
        worse = sum(x > math.log(1.01) for x in ratios)
        better = sum(x < -math.log(1.01) for x in ratios)
        print(f"{name:12} {cadence:12} {len(rids):4} {sum(a[r][2] for r in rids):10.3f} "
              f"{sum(b[r][2] for r in rids):10.3f} {gm:9.3f} {worse:5} {better:6}")

    for (fam, cadence), rids in sorted(groups.items()):
        line(fam, cadence, rids)
    line("all", "", both)
    change = {r: abs(math.log(max(b[r][2], 1e-9) / max(a[r][2], 1e-9))) for r in both}
    moved = sorted((r for r in both if change[r] > math.log(1.01)), key=lambda r: -change[r])[:8]
    print("moved most: " + (", ".join(f"{r} {a[r][2]:.3f} -> {b[r][2]:.3f}" for r in moved) or "none"))
    return 0


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rfidbot", default=os.path.join("target", "release", "rfidbot"))
    parser.add_argument("--jobs", type=int, default=2)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("logs")
    p.add_argument("dir")
    p = sub.add_parser("run")
    p.add_argument("dir")
    p.add_argument("tag")
    p.add_argument("--more", action="store_true")
    p.add_argument("--office", action="store_true")
    p = sub.add_parser("compare")
    p.add_argument("dir")
    p.add_argument("a")
    p.add_argument("b")
    args = parser.parse_args()
    if args.command == "logs":
        make_logs(args)
        return 0
    if args.command == "run":
        return run_all(args)
    return compare(args)


if __name__ == "__main__":
    sys.exit(main())
