#!/usr/bin/env bash
# Other lasers on a bundled world: the world and route of WORLD (default maps/loop), its
# sim.toml with the seed set and only the [laser] (and, for the short-range ones, the range
# noise and the speed) changed, simulated and mapped end to end; ATE, the similarity
# scale (truth / estimate: above 1, the map came out short) and map F1 per laser and seed.
# The README's "Known limitation: a laser that sees behind" quotes it.
#
# usage: [LASERS="sick f240 f270 f360 lds urg"] [FLAGS="--linear-update 0.5"] [OFFGRID=1]
#        benches/lasers.sh [WORLD] [SEEDS]
#   sick  the bundled laser: 180 beams over 180 degrees (FLASER)
#   fNNN  NNN beams over NNN degrees, the world's range and noise
#   dNNN  NNN beams over 180 degrees (d1081: 1/6 degree apart, d540, d360)
#   h1081 1,081 beams over 270 degrees (a Hokuyo UTM-30LX's 0.25 degrees)
#   lds   360 beams over 360 degrees, 3.5 m, 3 cm noise, 0.22 m/s (a TurtleBot's LDS)
#   urg   682 beams over 240 degrees, 5.6 m, 1.5 cm noise (a Hokuyo URG)
#   rear  the bundled laser turned to look backwards (offset [0, 0, pi]): what a robot
#         driving in reverse sees
# FLAGS go to every `gridslam map`. OFFGRID=1 moves the world's origin by a fraction of a
# cell (-0.0123, +0.0129 m: no wall on the maps' cell boundaries) and drives the route at
# 0.973 times the world's speed (no scan a whole number of cells from the last), as the
# README's "Known limitation: lasers with many beams per degree" measures the lasers.
set -euo pipefail
world=${1:-maps/loop}
seeds=${2:-3}
cargo build --release --quiet
bin=${GRIDSLAM:-target/release/gridslam}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The world's sim.toml with `key = value` set in `section` (the key replaced if present,
# added at the section's start otherwise).
set_key() { # file section key value ("" for the top level)
  python3 - "$@" <<'PY'
import re, sys
path, section, key, value = sys.argv[1:]
lines = open(path).read().split("\n")
current, header, found = "", None, False
for i, line in enumerate(lines):
    m = re.match(r"\s*\[([^\]]+)\]", line)
    if m:
        current = m.group(1)
        if current == section:
            header = i
    elif current == section and re.match(rf"\s*{key}\s*=", line):
        lines[i] = f"{key} = {value}"
        found = True
if not found:
    if section == "":
        lines.insert(0, f"{key} = {value}")
    elif header is None:
        lines += [f"[{section}]", f"{key} = {value}"]
    else:
        lines.insert(header + 1, f"{key} = {value}")
open(path, "w").write("\n".join(lines))
PY
}

worldyaml="$world/world.yaml"
if [ "${OFFGRID:-0}" = 1 ]; then
  mkdir -p "$work/world"
  python3 - "$world/world.yaml" "$work/world/world.yaml" <<'PY'
import os, re, sys
src, dst = sys.argv[1:]
text = open(src).read()
def moved(m):
    x, y, t = (float(v) for v in m.group(1).split(","))
    return f"origin: [{x - 0.0123}, {y + 0.0129}, {t}]"
text = re.sub(r"origin: \[([^\]]*)\]", moved, text)
# The image where the original names it (relative to the original's directory).
here = os.path.dirname(os.path.abspath(src))
text = re.sub(r"^image: *(\S+)", lambda m: "image: " + os.path.normpath(os.path.join(here, m.group(1))), text, flags=re.M)
open(dst, "w").write(text)
PY
  worldyaml="$work/world/world.yaml"
fi

printf '%-6s %4s %9s %9s %6s\n' laser seed ate_m scale f1
for laser in ${LASERS:-sick f240 f270 f360 lds urg}; do
  for seed in $(seq 0 $((seeds - 1))); do
    d="$work/$laser-$seed"
    mkdir -p "$d"
    cp "$world/sim.toml" "$d/sim.toml"
    set_key "$d/sim.toml" "" seed "$seed"
    case "$laser" in
      sick) ;;
      f[0-9]*)
        n=${laser#f}
        set_key "$d/sim.toml" laser n_beams "$n"
        set_key "$d/sim.toml" laser field_of_view_deg "$n.0" ;;
      lds)
        set_key "$d/sim.toml" laser n_beams 360
        set_key "$d/sim.toml" laser field_of_view_deg 360.0
        set_key "$d/sim.toml" laser sensor_range_m 3.5
        set_key "$d/sim.toml" laser max_range_m 4.0
        set_key "$d/sim.toml" range_noise sigma_m 0.03
        set_key "$d/sim.toml" range_noise rounding_m 0.001
        set_key "$d/sim.toml" motion speed_mps 0.22
        set_key "$d/sim.toml" motion turn_rate_radps 0.8 ;;
      urg)
        set_key "$d/sim.toml" laser n_beams 682
        set_key "$d/sim.toml" laser field_of_view_deg 240.0
        set_key "$d/sim.toml" laser sensor_range_m 5.6
        set_key "$d/sim.toml" laser max_range_m 6.0
        set_key "$d/sim.toml" range_noise sigma_m 0.015
        set_key "$d/sim.toml" range_noise rounding_m 0.001 ;;
      d[0-9]*)
        set_key "$d/sim.toml" laser n_beams "${laser#d}" ;;
      h1081)
        set_key "$d/sim.toml" laser n_beams 1081
        set_key "$d/sim.toml" laser field_of_view_deg 270.0 ;;
      rear)
        set_key "$d/sim.toml" laser offset "[0.0, 0.0, 3.141592653589793]" ;;
      *) echo "unknown laser $laser" >&2; exit 2 ;;
    esac
    if [ "${OFFGRID:-0}" = 1 ]; then
      speed=$(awk -F' *= *' '/^speed_mps/{print $2 * 0.973}' "$d/sim.toml")
      set_key "$d/sim.toml" motion speed_mps "$speed"
    fi
    "$bin" simulate "$worldyaml" --route "$world/route.txt" --config "$d/sim.toml" \
      -o "$d/sim" > /dev/null 2> "$d/sim.log" || { cat "$d/sim.log" >&2; exit 1; }
    # shellcheck disable=SC2086
    "$bin" map "$d/sim/log.clf.gz" -o "$d/map" -q --seed "$seed" --no-check ${FLAGS:-}
    "$bin" eval trajectory --json "$d/map/trajectory.tum" "$d/sim/truth.tum" > "$d/ate.json"
    "$bin" eval map --json "$d/map/map.yaml" "$worldyaml" > "$d/f1.json"
    python3 - "$laser" "$seed" "$d/ate.json" "$d/f1.json" <<'PY'
import json, sys
laser, seed, ate, f1 = sys.argv[1:]
a = json.load(open(ate))["ate"]
f = json.load(open(f1))["f1"]
print(f"{laser:<6} {seed:>4} {a['rmse_m']:9.3f} {a['scale']:9.4f} {f:6.3f}")
PY
  done
done
