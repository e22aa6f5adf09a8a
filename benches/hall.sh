#!/usr/bin/env bash
# Speed and memory at scale: the simulated large hall (maps/hall, 90 m × 64 m, 50 m laser,
# 181 beams, scans 1.05 m apart, three laps), end to end through the CLI, release build.
#
# usage: [RUNS=3] [PARTICLES=30] [SEED=0] [PERF=1] [SWEEP=1] [SWEEP_PARTICLES=1,3,10,30,100]
#        [LABEL=baseline] [WORK=DIR (keep the runs' outputs)] [REPORT_ONLY=1] benches/hall.sh
#
# 1. RUNS runs of `gridslam map` at PARTICLES: the median (and min–max) of the time per
#    processed scan (filter_s / processed_scans from stats.json, and user CPU of the whole
#    process / processed scans), wall time, each phase's wall time, peak RSS
#    (/usr/bin/time -v), peak map bytes (stats.json), ATE against truth.tum
#    (`gridslam eval trajectory`) and map F1 against the world (`gridslam eval map`).
# 2. PERF=1: `perf record -g` of one run without refinement, back end and check (the filter
#    plus reading, rendering and writing), split with `perf report --no-children --sort
#    symbol` into match, insert, field update, copy-on-write copies and the rest, as a share
#    of the samples and as CPU time per processed scan.
# 3. The memory split at the maps' peak (examples/map_memory.rs): grid tiles, field tiles,
#    tile tables, and the scans held.
# 4. SWEEP=1: `gridslam sweep` over SWEEP_PARTICLES, one seed: time, peak memory, ATE.
# Results: benches/results/hall-$LABEL.{md,csv} and (SWEEP=1) hall-sweep.{md,csv}.
# The load average is printed before and after: the machine's two cores may be shared.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${RUNS:-3}
particles=${PARTICLES:-30}
seed=${SEED:-0}
label=${LABEL:-baseline}
log=maps/hall/log.clf.gz
cargo build --release --quiet --bin gridslam --example map_memory
bin=${GRIDSLAM:-target/release/gridslam}
target_dir=${CARGO_TARGET_DIR:-target}
if [ -n "${WORK:-}" ]; then
  work=$WORK; mkdir -p "$work"          # kept, for a look at the runs' outputs
else
  work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
fi
results=benches/results
mkdir -p "$results"
if [ -z "${REPORT_ONLY:-}" ]; then   # REPORT_ONLY=1 WORK=DIR: only the tables, from DIR
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)" | tee "$work/load.txt"

for i in $(seq 1 "$runs"); do
  out="$work/run$i"
  /usr/bin/time -v "$bin" map "$log" -o "$out" -q --force --particles "$particles" --seed "$seed" 2> "$out.time"
  "$bin" eval trajectory --json "$out/trajectory.tum" maps/hall/truth.tum > "$out.ate"
  "$bin" eval map --json "$out/map.yaml" maps/hall/world.yaml > "$out.f1"
  echo "run $i of $runs done (load $(cut -d' ' -f1 /proc/loadavg))" >&2
done

perf_txt="$work/perf.txt"
if [ "${PERF:-1}" = 1 ]; then
  perf record -q -g -o "$work/perf.data" -- "$bin" map "$log" -o "$work/perf-run" -q --force \
    --particles "$particles" --seed "$seed" --no-refine --no-loop-closure --no-check \
    2> "$work/perf-run.err" > /dev/null
  perf report -i "$work/perf.data" --no-children --sort symbol --stdio 2> /dev/null \
    | grep -E '^ +[0-9.]+%' > "$perf_txt" || true
  cp "$work/perf-run/stats.json" "$work/perf-stats.json"
  # CPU time of the profiled run: the cpu-clock event count (ns) perf reports.
  perf report -i "$work/perf.data" --stdio --sort comm 2> /dev/null | grep -E '^# (Samples|Event count)' \
    > "$work/perf-head.txt" || true
else
  : > "$perf_txt"
fi

"$target_dir/release/examples/map_memory" "$log" "$particles" 1000000 > "$work/memory.csv"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$work/load.txt"
fi

python3 - "$work" "$runs" "$particles" "$label" "$results" <<'PY'
import json, re, statistics, sys, os
work, runs, particles, label, results = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]

def time_v(path):
    t = open(path).read()
    wall = t.split("Elapsed (wall clock) time (h:mm:ss or m:ss): ")[1].split()[0]
    parts = [float(p) for p in wall.split(":")]
    secs = parts[-1] + 60 * parts[-2] + (3600 * parts[-3] if len(parts) > 2 else 0)
    user = float(re.search(r"User time \(seconds\): ([\d.]+)", t).group(1))
    sys_ = float(re.search(r"System time \(seconds\): ([\d.]+)", t).group(1))
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) / 1024
    return secs, user, sys_, rss

rows = []
for i in range(1, runs + 1):
    st = json.load(open(f"{work}/run{i}/stats.json"))
    wall, user, sys_, rss = time_v(f"{work}/run{i}.time")
    ate = json.load(open(f"{work}/run{i}.ate"))["ate"]
    f1 = json.load(open(f"{work}/run{i}.f1"))
    n = st["processed_scans"]
    tm = st["timings"]
    rows.append({
        "processed_scans": n,
        "filter_ms_per_scan": 1000 * tm["filter_s"] / n,
        "user_cpu_ms_per_scan": 1000 * user / n,
        "wall_s": wall, "user_cpu_s": user, "sys_cpu_s": sys_,
        "read_s": st["read_s"], "filter_s": tm["filter_s"], "backend_s": tm["backend_s"],
        "refine_s": tm["refine_s"], "render_s": tm["render_s"], "check_s": tm["check_s"],
        "write_s": st["write_s"],
        "peak_rss_mib": rss, "peak_map_mib": st["peak_map_bytes"] / 2**20,
        "ate_rmse_m": ate["rmse_m"], "map_f1": f1["f1"],
    })

keys = list(rows[0].keys())
def med(k): return statistics.median(r[k] for r in rows)
def rng(k): return min(r[k] for r in rows), max(r[k] for r in rows)
fmt = {"processed_scans": "{:.0f}", "ate_rmse_m": "{:.4f}", "map_f1": "{:.3f}",
       "filter_ms_per_scan": "{:.1f}", "user_cpu_ms_per_scan": "{:.1f}"}
def f(k, v): return fmt.get(k, "{:.2f}").format(v)

load = open(f"{work}/load.txt").read().strip().replace("\n", "; ")
with open(f"{results}/hall-{label}.csv", "w") as c:
    c.write("run," + ",".join(keys) + "\n")
    for i, r in enumerate(rows, 1):
        c.write(f"{i}," + ",".join(f(k, r[k]) for k in keys) + "\n")

lines = [f"# maps/hall, {particles} particles, {runs} runs ({load})", "",
         "| figure | median | min–max |", "|---|---:|---:|"]
for k in keys:
    lo, hi = rng(k)
    lines.append(f"| {k} | {f(k, med(k))} | {f(k, lo)}–{f(k, hi)} |")

# Per-phase split of the profiled run (filter + read + render + write, no refinement,
# back end or check).
cats = [  # first match wins
    ("match (scan_score, hill climb)", r"scan_score|hill_climb|scan_log_likelihood|sum_samples|corners_across_tiles|sample_across_tiles"),
    ("wide search (branch and bound, its grids)", r"branch_and_bound|PrecomputedGrids|wide_search|score_patch"),
    ("insert (TiledGrid::insert_scan: plan_scan + apply_plan)", r"insert_scan|plan_scan|apply_plan|for_each_cell_on_line|ensure_covers"),
    ("field update (LikelihoodField update/stamp/recompute)", r"LikelihoodField|FieldTile"),
    ("copy-on-write copies (memmove, TileTable::get_mut, clones)", r"memmove|memcpy|TileTable|make_mut|[Cc]lone"),
    ("allocation (malloc/free, memset of new tiles, drops)", r"malloc|free|_int_|realloc|unlink_chunk|memset|drop_in_place|page|clear_page"),
]
perf = []
for line in open(f"{work}/perf.txt"):
    m = re.match(r"\s+([\d.]+)%\s+\[(.)\]\s+(.*)", line)
    if m:  # the symbol, without the empty columns perf pads the line with
        perf.append((float(m.group(1)), re.split(r"\s{2,}", m.group(3).strip())[0]))
if perf:
    ps = json.load(open(f"{work}/perf-stats.json"))
    n = ps["processed_scans"]
    # CPU time of the profiled run: the cpu-clock event count, nanoseconds.
    head = open(f"{work}/perf-head.txt").read()
    cpu_s = int(re.search(r"Event count \(approx.\): (\d+)", head).group(1)) / 1e9
    cpu_ms = 1000 * cpu_s / n
    share = {c: 0.0 for c, _ in cats}
    share["rest"] = 0.0
    top = {c: [] for c in share}
    for pct, sym in perf:
        cat = next((c for c, rx in cats if re.search(rx, sym)), "rest")
        share[cat] += pct
        top[cat].append((pct, sym))
    lines += ["", f"## Where the CPU time goes (perf, one run with --no-refine --no-loop-closure --no-check; "
              f"{n} processed scans, {cpu_s:.1f} s CPU = {cpu_ms:.1f} ms per processed scan)", "",
              "| phase | share of samples | CPU ms per processed scan | largest symbols |", "|---|---:|---:|---|"]
    for c in share:
        syms = ", ".join(f"`{s.replace('gridslam::', '')}` {p:.1f} %" for p, s in sorted(top[c], reverse=True)[:3])
        lines.append(f"| {c} | {share[c]:.1f} % | {share[c] / 100 * cpu_ms:.2f} | {syms} |")
    with open(f"{results}/hall-{label}-perf.txt", "w") as o:
        for pct, sym in perf[:60]:
            o.write(f"{pct:6.2f}%  {sym}\n")

mem = [l.strip() for l in open(f"{work}/memory.csv") if l.strip() and not l.startswith("#")]
peak = mem[-1].split(",")
names = mem[0].split(",")
lines += ["", "## Memory at the maps' peak (examples/map_memory.rs, shared tiles counted once)", "",
          "| part | MiB |", "|---|---:|"]
label_of = {"grid_mib": "grid tiles (log-odds + known bits)", "field_mib": "likelihood-field tiles",
            "tables_mib": "tile tables", "maps_mib": "all maps", "scans_mib": "scans held (ranges)"}
lines.append(f"| at scan | {peak[0]} |")
for k, v in zip(names[1:], peak[1:]):
    lines.append(f"| {label_of[k]} | {v} |")
text = "\n".join(lines) + "\n"
open(f"{results}/hall-{label}.md", "w").write(text)
print(text)
PY

if [ "${SWEEP:-1}" = 1 ] && [ -z "${REPORT_ONLY:-}" ]; then
  "$bin" sweep "$log" --particles "${SWEEP_PARTICLES:-1,3,10,30,100}" --seeds 1 --first-seed "$seed" \
    --ground-truth maps/hall/truth.tum --true-map maps/hall/world.yaml -o "$work/sweep" -q
  cp "$work/sweep/sweep.md" "$results/hall-sweep.md"
  cp "$work/sweep/sweep.csv" "$results/hall-sweep.csv"
  cat "$results/hall-sweep.md"
fi
echo "written: $results/hall-$label.{md,csv}, $results/hall-$label-perf.txt$( [ "${SWEEP:-1}" = 1 ] && [ -z "${REPORT_ONLY:-}" ] && echo ", $results/hall-sweep.{md,csv}")"
