#!/usr/bin/env bash
# Peak memory of `gridslam map` on a log larger than memory should have to hold: a ROS
# user's recording at 40 Hz with 1,081 beams, simulated on the fly in maps/long_loop (a
# 350 m x 150 m corridor loop driven at 1 m/s, about 1,010 s a lap). Not part of
# `cargo test` or `cargo bench`; run it by hand from the repository root:
#
#   cargo build --release
#   HOURS=2 benches/large_log_memory.sh            # 7 laps, ~283,000 scans, 2.4 GB of ranges
#   ROUTE=my_route.txt benches/large_log_memory.sh # another route (README: 436 m, 7.3 min)
#   BASE=/path/to/older/gridslam benches/large_log_memory.sh   # also measure that binary
#   FORMATS=bag benches/large_log_memory.sh        # only the bag runs (default: "carmen bag")
#
# It prints the scans, the log's size, and the wall time and peak RSS (GNU time's
# "Maximum resident set size") of each run; the outputs of the runs are compared with cmp.
# The bag runs convert the log to a ROS 2 MCAP bag with `gridslam convert` (itself streamed:
# the log is beyond the default --scan-memory), then map the bag streamed and in memory and
# compare the outputs with each other and with the CARMEN log's.
set -euo pipefail

HOURS=${HOURS:-2}
ROUTE=${ROUTE:-}
DIR=${DIR:-/tmp/gridslam-large-log}
BIN=${BIN:-target/release/gridslam}
BASE=${BASE:-}
PARTICLES=${PARTICLES:-30}
FORMATS=${FORMATS:-carmen bag}

mkdir -p "$DIR"
if [ ! -s "$DIR/sim/log.clf.gz" ]; then
    sed -e 's/^scan_rate_hz = .*/scan_rate_hz = 40.0/' -e 's/^n_beams = .*/n_beams = 1081/' \
        maps/long_loop/sim.toml > "$DIR/sim.toml"
    laps=$(awk -v h="$HOURS" 'BEGIN { l = int(h * 3600 / 1010 + 0.5); print (l < 1 ? 1 : l) }')
    {
        echo "5.5 16"
        for _ in $(seq "$laps"); do
            printf '5.5 5.5\n355.5 5.5\n355.5 155.5\n5.5 155.5\n'
        done
        echo "5.5 5.5"
    } > "$DIR/route.txt"
    [ -n "$ROUTE" ] && cp "$ROUTE" "$DIR/route.txt"
    "$BIN" simulate maps/long_loop/world.yaml --route "$DIR/route.txt" \
        --config "$DIR/sim.toml" -o "$DIR/sim" --force
fi
scans=$(zcat "$DIR/sim/log.clf.gz" | grep -c '^FLASER')
echo "log: $DIR/sim/log.clf.gz, $scans scans, $(du -h "$DIR/sim/log.clf.gz" | cut -f1) gzip"

timed() { # name command... ; GNU time's report in $DIR/time-name.txt
    local name=$1
    shift
    /usr/bin/time -v "$@" 2> "$DIR/time-$name.txt"
    echo "$name: wall $(grep 'Elapsed (wall' "$DIR/time-$name.txt" | awk '{print $NF}')," \
        "peak RSS $(grep 'Maximum resident' "$DIR/time-$name.txt" | awk '{printf "%.0f MB", $NF / 1024}')"
}

run() { # name binary log extra-flags...
    local name=$1 bin=$2 log=$3
    shift 3
    timed "$name" "$bin" map "$log" -o "$DIR/out-$name" --force -q \
        --particles "$PARTICLES" --seed 1 "$@"
}

same() { # name other: cmp of the outputs
    for f in trajectory.tum map.pgm; do
        cmp "$DIR/out-$1/$f" "$DIR/out-$2/$f" && echo "$f: $1 = $2"
    done
}

# Read again for each later stage (the default beyond 256 MiB of scans; forced here so a
# shorter log shows it too), and held in memory as before.
case " $FORMATS " in *" carmen "*)
    run streamed "$BIN" "$DIR/sim/log.clf.gz" --scan-memory 0
    run memory "$BIN" "$DIR/sim/log.clf.gz" --scan-memory 1000000
    if [ -n "$BASE" ]; then
        run base "$BASE" "$DIR/sim/log.clf.gz"
    fi
    for other in memory ${BASE:+base}; do
        same streamed "$other"
    done
    ;;
esac

case " $FORMATS " in *" bag "*)
    if [ ! -s "$DIR/sim/log.mcap" ]; then
        timed convert "$BIN" convert "$DIR/sim/log.clf.gz" -o "$DIR/sim/log.mcap" --force
    fi
    echo "bag: $DIR/sim/log.mcap, $(du -h "$DIR/sim/log.mcap" | cut -f1)"
    run bag-streamed "$BIN" "$DIR/sim/log.mcap" --scan-memory 0
    run bag-memory "$BIN" "$DIR/sim/log.mcap" --scan-memory 1000000
    same bag-streamed bag-memory
    # Equal only when the log's ranges survive float32 (at most 7 significant digits; the
    # simulated log's do not: 0.8300000000000001), so a difference is reported, not fatal.
    if [ -d "$DIR/out-streamed" ]; then
        same bag-streamed streamed || echo "bag and CARMEN outputs differ (float32 ranges)"
    fi
    ;;
esac
