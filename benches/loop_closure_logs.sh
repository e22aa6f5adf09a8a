#!/usr/bin/env bash
# The back end on the real logs: relations error and phase timings (stats.json) of
# `gridslam map` with the back end (default), with it but without the submap edges
# (--no-submap-edges: consecutive edges only) and without it (--no-loop-closure), per seed,
# then the medians, as the README reports.
#
# usage: benches/loop_closure_logs.sh [DATA_DIR] [SEEDS] [PARTICLES] [LOGS]
#   DATA_DIR holds LOG.clf.bz2 and LOG.relations (default ../shared/data)
#   LOGS     space-separated log names (default "intel aces fr079")
set -euo pipefail
data=${1:-../shared/data}
seeds=${2:-5}
particles=${3:-30}
logs=${4:-intel aces fr079}
cargo build --release --quiet
bin=target/release/gridslam
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for log in $logs; do
  for mode in backend no-submap-edges no-loop-closure; do
    flag=""; [ "$mode" != backend ] && flag="--$mode"
    for seed in $(seq 0 $((seeds - 1))); do
      out="$work/$log-$mode-$seed"
      "$bin" map "$data/$log.clf.bz2" -o "$out" -q --particles "$particles" --seed "$seed" $flag
      "$bin" eval relations --json "$out/trajectory.tum" "$data/$log.relations" > "$out.rel"
      python3 - "$log" "$mode" "$seed" "$out.rel" "$out/stats.json" <<'PY'
import json, sys
log, mode, seed, rel, st = sys.argv[1:]
r = json.load(open(rel)); s = json.load(open(st)); t = s["timings"]; b = s.get("backend") or {}
run = t["filter_s"] + t["backend_s"] + t["refine_s"] + t["render_s"]
print(f"{log} {mode} {seed} {r['translation_m']['mean']:.4f} {r['rotation_deg']['mean']:.3f} "
      f"{t['filter_s']:.2f} {t['backend_s']:.2f} {run:.2f} {s['total_s']:.2f} "
      f"{b.get('closures_considered', 0)} {b.get('closures_accepted', 0)} {b.get('rejected_by_kernel', 0)}")
PY
    done
  done
done | tee "$work/all.txt"
echo "medians: log mode trans_m rot_deg filter_s backend_s mapping_s total_s"
python3 - "$work/all.txt" <<'PY'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
keys = sorted({(r[0], r[1]) for r in rows})
for k in keys:
    rs = [r for r in rows if (r[0], r[1]) == k]
    med = lambda i: statistics.median(float(r[i]) for r in rs)
    print(k[0], k[1], *(f"{med(i):.4f}" for i in range(3, 9)))
PY
