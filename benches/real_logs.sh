#!/usr/bin/env bash
# Accuracy, speed and memory of `gridslam map` on the real logs, end to end through the CLI
# (reading, mapping, refinement, rendering and writing all outputs), as the README reports.
#
# usage: [LOGS="intel aces fr079"] [MODES="default no-refine"] benches/real_logs.sh [DATA_DIR] [SEEDS] [PARTICLES]
#   DATA_DIR  holds LOG.clf.bz2 and LOG.relations for each log (default ../shared/data)
#   MODES     default | no-refine | wide-off | gaussian | gaussian-axes | gaussian-wide-off (space separated)
# Prints one line per (log, seed, mode): relations error, wall time and peak RSS
# (/usr/bin/time -v), then the median over the seeds.
set -euo pipefail
data=${1:-../shared/data}
seeds=${2:-5}
particles=${3:-30}
cargo build --release --quiet
bin=${GRIDSLAM:-target/release/gridslam}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
printf '%-6s %-17s %4s %9s %9s %9s %9s %8s %8s\n' log mode seed trans_m trans_sd rot_deg rot_sd wall_s rss_mb
for log in ${LOGS:-intel aces fr079}; do
  for mode in ${MODES:-default no-refine}; do
    case "$mode" in
      default) flag="" ;;
      no-refine) flag="--no-refine" ;;
      wide-off) flag="--wide-search off" ;;
      gaussian) flag="--proposal gaussian" ;;
      gaussian-axes) flag="--proposal gaussian --gaussian-sampling axes" ;;
      gaussian-wide-off) flag="--proposal gaussian --wide-search off" ;;
      *) echo "unknown mode $mode" >&2; exit 2 ;;
    esac
    for seed in $(seq 0 $((seeds - 1))); do
      out="$work/$log-$mode-$seed"
      /usr/bin/time -v "$bin" map "$data/$log.clf.bz2" -o "$out" -q --particles "$particles" --seed "$seed" $flag \
        2> "$out.time"
      "$bin" eval relations --json "$out/trajectory.tum" "$data/$log.relations" > "$out.rel"
      python3 - "$log" "$mode" "$seed" "$out.rel" "$out.time" <<'PY'
import json, re, sys
log, mode, seed, rel, tm = sys.argv[1:]
r = json.load(open(rel))
t = open(tm).read()
wall = t.split("Elapsed (wall clock) time (h:mm:ss or m:ss): ")[1].split()[0]
parts = [float(p) for p in wall.split(":")]
secs = parts[-1] + 60 * parts[-2] + (3600 * parts[-3] if len(parts) > 2 else 0)
rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) / 1024
print(f"{log:<6} {mode:<17} {seed:>4} {r['translation_m']['mean']:9.4f} {r['translation_m']['std']:9.4f} "
      f"{r['rotation_deg']['mean']:9.3f} {r['rotation_deg']['std']:9.3f} {secs:8.2f} {rss:8.1f}")
PY
    done
  done
done | tee "$work/all.txt"
echo
echo "medians over $seeds seeds:"
python3 - "$work/all.txt" <<'PY'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
for key in sorted({(r[0], r[1]) for r in rows}):
    sel = [r for r in rows if (r[0], r[1]) == key]
    med = lambda i: statistics.median(float(r[i]) for r in sel)
    worst = max(float(r[3]) for r in sel)
    print(f"{key[0]:<6} {key[1]:<17} trans {med(3):.4f} m  rot {med(5):.3f} deg  wall {med(7):.2f} s  "
          f"rss {med(8):.0f} MB  worst-seed trans {worst:.4f} m")
PY
