#!/usr/bin/env python3
"""Where a run breaks (relations error) against where the map check flags it.

    benches/map_check_vs_relations.py RUN_DIR RELATIONS [BROKEN_M]

RUN_DIR is a `gridslam map` output (trajectory.tum, stats.json with the check). A relation
(Kuemmerle et al. 2009) is broken when its translation error exceeds BROKEN_M (default
0.3 m). Prints, per flagged stretch, the largest error of the relations with an end inside
it (a stretch is "where the run breaks" when that error is broken), and per broken local
relation (|t2 - t1| <= 10 s) whether a stretch lies within 10 s of it. For a stretch on
relations that are not broken, the other passes of the trajectory within 2 m of its worst
point are listed with their largest relation error: the check flags the pass that
disagrees with the map's consensus, and that may be the right pass of a place that a
broken pass put elsewhere.
"""
import json
import math
import sys


def tum(path):
    poses = {}
    for line in open(path):
        if line.startswith('#') or not line.strip():
            continue
        f = line.split()
        t, x, y, qz, qw = float(f[0]), float(f[1]), float(f[2]), float(f[6]), float(f[7])
        poses.setdefault(round(t * 1e6), (x, y, 2 * math.atan2(qz, qw)))
    return poses


def between(a, b):
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(a[2]), math.sin(a[2])
    return (c * dx + s * dy, -s * dx + c * dy, b[2] - a[2])


def relation_errors(traj, rel_path):
    poses = tum(traj)
    out = []
    for line in open(rel_path):
        f = line.split()
        if len(f) < 8:
            continue
        t1, t2 = float(f[0]), float(f[1])
        rx, ry = float(f[2]), float(f[3])
        a, b = poses.get(round(t1 * 1e6)), poses.get(round(t2 * 1e6))
        if a is None or b is None:
            continue
        d = between(a, b)
        out.append((min(t1, t2), max(t1, t2), math.hypot(d[0] - rx, d[1] - ry)))
    return out


def revisits(traj, s, errors):
    """Other passes (runs of poses outside the stretch) within 2 m of its worst point."""
    wx, wy = s['worst_x_m'], s['worst_y_m']
    near = [t for t, p in traj if math.hypot(p[0] - wx, p[1] - wy) < 2.0
            and not (s['start_s'] - 5 <= t <= s['end_s'] + 5)]
    passes = []
    for t in near:
        if passes and t - passes[-1][1] < 5:
            passes[-1][1] = t
        else:
            passes.append([t, t])
    out = []
    for a, b in passes:
        e = max((e for t1, t2, e in errors if a - 2 <= t1 <= b + 2 or a - 2 <= t2 <= b + 2),
                default=float('nan'))
        out.append((a, b, e))
    return out


def main():
    run, rel = sys.argv[1], sys.argv[2]
    broken = float(sys.argv[3]) if len(sys.argv) > 3 else 0.3
    check = json.load(open(run + '/stats.json'))['check']
    t0 = check['log_start_s']
    errors = relation_errors(run + '/trajectory.tum', rel)
    traj = sorted((t / 1e6, p) for t, p in tum(run + '/trajectory.tum').items())
    stretches = check['stretches']
    false_alarms = 0
    for s in stretches:
        lo, hi = s['start_s'] - 2, s['end_s'] + 2
        touching = [e for t1, t2, e in errors if lo <= t1 <= hi or lo <= t2 <= hi]
        worst = max(touching, default=float('nan'))
        ok = worst > broken
        false_alarms += 0 if ok else 1
        print('stretch t %7.1f-%7.1f s (scans %d-%d): %3d relations, max error %.3f m -> %s'
              % (s['start_s'] - t0, s['end_s'] - t0, s['first_scan'], s['last_scan'],
                 len(touching), worst, 'broken' if ok else 'NOT broken (false alarm)'))
        if not ok:
            for a, b, e in revisits(traj, s, errors):
                print('    other pass within 2 m: t %7.1f-%7.1f s, max relation error %.3f m'
                      % (a - t0, b - t0, e))
    local = [(t1, t2, e) for t1, t2, e in errors if t2 - t1 <= 10 and e > broken]
    missed = 0
    for t1, t2, e in local:
        near = any(s['start_s'] - 10 <= t2 and t1 <= s['end_s'] + 10 for s in stretches)
        missed += 0 if near else 1
    print('relations %d, max error %.3f m; broken (> %.2f m) %d, of them local (<= 10 s) %d, '
          'local broken ones without a stretch within 10 s: %d; stretches %d, '
          'on no broken relation: %d'
          % (len(errors), max(e for _, _, e in errors), broken,
             sum(1 for _, _, e in errors if e > broken), len(local), missed,
             len(stretches), false_alarms))


if __name__ == '__main__':
    main()
