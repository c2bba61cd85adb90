#!/usr/bin/env bash
# tps-devs against the fastest published event-driven hard-sphere code (Smallenburg's
# single-event EDMD, Eur. Phys. J. E 45, 22, 2022), on the same hard-sphere gas, alternating.
#
#   benches/peer.sh [N ETA ROUNDS EVENTS]     defaults: 97556 0.40 3 2000000
#
# Each round times the peer (its run.sh: the collisions between simulated t = 1 and t = 8, so
# its set-up and the melting of its fcc start cancel) and then tps-devs (`bench gas`, which
# times the events after a warm-up of N events), and the order alternates between rounds so
# that a slow spell of a shared machine falls on both. Prints one JSON line per round and a
# last line with the median ratio (tps-devs events/s over peer collisions/s) and the load.
# The peer lives outside this repository (PEER, default ../shared/peers/edmd-single beside the
# project); without it the script says so and exits 0.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
peer=${PEER:-$here/../shared/peers/edmd-single}
n=${1:-97556}; eta=${2:-0.40}; rounds=${3:-3}; events=${4:-2000000}
if [ ! -x "$peer/run.sh" ]; then
  echo "benches/peer.sh: no peer at $peer (set PEER); skipped" >&2
  exit 0
fi
if [ "$rounds" -lt 3 ]; then
  echo "benches/peer.sh: ROUNDS must be at least 3 (a median of fewer says little)" >&2
  exit 2
fi
cargo build --release --quiet --manifest-path "$here/Cargo.toml"
bin=$here/target/release/tps-devs
lattice=fcc
python3 -c "import sys; k = round(($n / 4) ** (1 / 3)); sys.exit(0 if 4 * k ** 3 == $n else 1)" \
  || lattice=random
ours() { "$bin" bench gas --n "$n" --eta "$eta" --lattice "$lattice" --events "$events" \
  | python3 -c "import json, sys; print(json.load(sys.stdin)['events_per_second'])"; }
theirs() { "$peer/run.sh" "$n" "$eta" 1 8 \
  | python3 -c "import json, sys; print(json.load(sys.stdin)['collisions_per_second'])"; }
ratios=()
for r in $(seq 1 "$rounds"); do
  load=$(cut -d' ' -f1 /proc/loadavg)
  if [ $((r % 2)) -eq 1 ]; then p=$(theirs); o=$(ours); else o=$(ours); p=$(theirs); fi
  ratio=$(python3 -c "print($o / $p)")
  ratios+=("$ratio")
  echo "{\"round\": $r, \"tps_devs_events_per_second\": $o, \"peer_collisions_per_second\": $p, \"ratio\": $ratio, \"load_before\": $load}"
done
python3 -c "
import statistics, sys
r = [float(x) for x in sys.argv[1:]]
print('{\"n\": $n, \"eta\": $eta, \"rounds\": %d, \"median_ratio\": %.3f, \"load_after\": %s}'
      % (len(r), statistics.median(r), open('/proc/loadavg').read().split()[0]))
" "${ratios[@]}"
