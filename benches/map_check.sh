#!/bin/sh
# Calibration of the map check (README, "Map check"): maps the bundled simulated logs and
# the real logs with settings that fold them and with the defaults, and prints per run the
# error against the truth (ATE and map F1, or the relations error) and the check's line.
#
#   benches/map_check.sh DATA_DIR OUT_DIR [SEEDS]
#
# DATA_DIR holds {intel,aces,fr079}.clf.bz2 and .relations (skipped when absent). Each run's
# outputs stay in OUT_DIR/<log>-<setting>-s<seed>/ for benches/map_check_vs_relations.py.
set -eu
data=$1
out=$2
seeds=${3:-5}
bin=${GRIDSLAM:-target/release/gridslam}
mkdir -p "$out"
run() { # name log args...
    name=$1; log=$2; shift 2
    "$bin" map "$log" -o "$out/$name" --force -q "$@" 2>"$out/$name.check" || true
    tail -n 1 "$out/$name.check"
}
for world in loop office; do
    for seed in $(seq 0 $((seeds - 1))); do
        for setting in default p1-norefine p1; do
            case $setting in
                default) args="";;
                p1-norefine) args="--particles 1 --no-refine";;
                p1) args="--particles 1";;
            esac
            name=$world-$setting-s$seed
            # shellcheck disable=SC2086
            line=$(run "$name" "maps/$world/log.clf.gz" --seed "$seed" $args)
            ate=$("$bin" eval trajectory "$out/$name/trajectory.tum" "maps/$world/truth.tum" |
                sed -n 's/.*rmse \([0-9.]*\) m.*/\1/p' | head -n 1)
            f1=$("$bin" eval map "$out/$name/map.yaml" "maps/$world/world.yaml" |
                sed -n 's/.*F1 \([0-9.]*\) .*/\1/p')
            echo "$name | ATE $ate m | F1 $f1 | $line"
        done
    done
done
for log in intel aces fr079; do
    [ -f "$data/$log.clf.bz2" ] || continue
    for setting in default p1-norefine; do
        case $setting in
            default) args="";;
            p1-norefine) args="--particles 1 --no-refine";;
        esac
        name=$log-$setting-s0
        # shellcheck disable=SC2086
        line=$(run "$name" "$data/$log.clf.bz2" $args)
        rel=$("$bin" eval relations "$out/$name/trajectory.tum" "$data/$log.relations" |
            sed -n 's/^translation *\([0-9.]*\) .*/\1/p')
        echo "$name | relations $rel m | $line"
    done
done
