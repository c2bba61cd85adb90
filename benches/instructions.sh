#!/usr/bin/env bash
# Instructions per physics event, counted by valgrind (callgrind), for five kinds of scene:
# a hard-sphere gas, a gas with random impulses, a tethered scene, the default nerve
# terminal and the terminal with its vesicles packed at the active zone. Each is the
# difference of two runs of different lengths, so set-up cancels.
# Instruction counts do not move with the load of a shared machine, unlike times.
#
#   benches/instructions.sh [KIND ...]     KIND: gas, ri-gas, tethered, pnt, pnt-compact
#                                          (default: all)
#
# Prints one JSON line per kind: kind, events (the difference), instructions_per_event.
# BIN=path measures another build of the program instead of this tree's release build.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
if [ -z "${BIN:-}" ]; then
  cargo build --release --quiet --manifest-path "$here/Cargo.toml"
fi
bin=${BIN:-$here/target/release/tps-devs}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT

# measure NAME CMD... : prints "instructions events" of one run; the command's stdout must
# hold a JSON line with "events", or it writes stats to $tmp/stats.json.
measure() {
  rm -f "$tmp/stats.json"
  valgrind --tool=callgrind --callgrind-out-file=/dev/null "$@" >"$tmp/out" 2>"$tmp/err"
  local ir; ir=$(grep 'Collected' "$tmp/err" | awk '{print $4}')
  local ev
  if [ -s "$tmp/stats.json" ]; then
    ev=$(python3 -c "import json; print(json.load(open('$tmp/stats.json'))['events'])")
  else
    ev=$(python3 -c "import json, sys; print(json.loads(open('$tmp/out').read().strip().splitlines()[-1])['events'])")
  fi
  echo "$ir $ev"
}

# report KIND "IR1 EV1" "IR2 EV2"
report() {
  python3 -c "
a, b = [list(map(int, s.split())) for s in ('$2', '$3')]
print('{\"kind\": \"$1\", \"events\": %d, \"instructions_per_event\": %.0f}'
      % (b[1] - a[1], (b[0] - a[0]) / (b[1] - a[1])))"
}

gas() { # gas N=4000, eta=0.40, fcc start, no random impulses
  local a b
  a=$(measure "$bin" bench gas --n 4000 --eta 0.4 --lattice fcc --events 200000)
  b=$(measure "$bin" bench gas --n 4000 --eta 0.4 --lattice fcc --events 600000)
  report gas "$a" "$b"
}

ri_gas() { # the same gas with random impulses at rate 1 per particle (alpha 0)
  local a b
  a=$(measure "$bin" bench gas --n 4000 --eta 0.3 --ri-rate 1 --events 200000)
  b=$(measure "$bin" bench gas --n 4000 --eta 0.3 --ri-rate 1 --events 600000)
  report ri-gas "$a" "$b"
}

tethered() { # chains of particles on taut tethers, elastic, in a walled box
  local a b s=$here/scenes/stiff/taut_chains.toml
  a=$(measure "$bin" run "$s" --events 100000 --quiet --out "$tmp/o" --stats "$tmp/stats.json")
  b=$(measure "$bin" run "$s" --events 300000 --quiet --out "$tmp/o" --stats "$tmp/stats.json")
  report tethered "$a" "$b"
}

pnt() { # the default nerve terminal (embedded), to t = 100 and to t = 300
  local a b
  a=$(measure "$bin" bench pnt --until 100)
  b=$(measure "$bin" bench pnt --until 300)
  report pnt "$a" "$b"
}

pnt_compact() { # the terminal with its vesicles packed at the active zone, t = 100 to 300
  local a b
  a=$(measure "$bin" bench pnt --scene "$here/scenes/pnt-compact.toml" --until 100)
  b=$(measure "$bin" bench pnt --scene "$here/scenes/pnt-compact.toml" --until 300)
  report pnt-compact "$a" "$b"
}

kinds=("$@"); [ ${#kinds[@]} -eq 0 ] && kinds=(gas ri-gas tethered pnt pnt-compact)
for k in "${kinds[@]}"; do
  case $k in
    gas) gas ;; ri-gas) ri_gas ;; tethered) tethered ;; pnt) pnt ;; pnt-compact) pnt_compact ;;
    *) echo "benches/instructions.sh: unknown kind '$k' (gas, ri-gas, tethered, pnt, pnt-compact)" >&2
       exit 2 ;;
  esac
done
