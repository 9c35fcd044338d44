#!/usr/bin/env bash
# Counts what one child of the Table-2 GA costs: the same numbers on every run, however loaded
# the shared machine is. Two runs of `planner/examples/ga_table2.rs` under cachegrind on one
# thread, LO and HI generations, with this processor's caches (32 KiB I1, 48 KiB D1 and, as the
# last level, its 2 MiB L2: the 480 MiB L3 it reports behaves like memory here); their
# difference over the (HI - LO) x (population - 2) children made in between, so that the table
# build and the first generations drop out.
#
#   planner/benches/count-ga.sh [METRIC] [LO] [HI]     (default: logdet 1500 2500; about 4 min)
set -euo pipefail
cd "$(dirname "$0")/../.."
metric=${1:-logdet}
lo=${2:-1500}
hi=${3:-2500}
if ! [[ $lo =~ ^[0-9]+$ && $hi =~ ^[0-9]+$ ]] || ((hi <= lo)); then
    echo "count-ga: LO and HI must be generation counts with HI > LO (got '$lo' '$hi')" >&2
    exit 2
fi
if ! command -v valgrind >/dev/null; then
    echo "count-ga: needs valgrind (Debian: apt-get install valgrind)" >&2
    exit 2
fi
cargo build --release -p planner --example ga_table2
bin="${CARGO_TARGET_DIR:-target}/release/examples/ga_table2"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
pids=()
for n in "$lo" "$hi"; do
    RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=yes \
        --I1=32768,8,64 --D1=49152,12,64 --LL=2097152,16,64 \
        --cachegrind-out-file="$tmp/$n.out" "$bin" "$metric" "$n" >"$tmp/$n.log" 2>&1 &
    pids+=($!)
done
for i in "${!pids[@]}"; do
    if ! wait "${pids[$i]}"; then
        echo "count-ga: the run of ${lo}/${hi} generations failed; its log:" >&2
        cat "$tmp/$( ((i == 0)) && echo "$lo" || echo "$hi").log" >&2
        exit 1
    fi
done
grep -h "generations" "$tmp/$lo.log" "$tmp/$hi.log"
population=$(grep -o "population [0-9]*" "$tmp/$hi.log" | cut -d' ' -f2)
# summary: Ir I1mr ILmr Dr D1mr DLmr Dw D1mw DLmw
awk -v lo="$lo" -v hi="$hi" -v metric="$metric" -v pop="$population" '
    /^summary:/ { for (i = 2; i <= NF; i++) v[FILENAME, i] = $i; files[++n] = FILENAME }
    END {
        children = (hi - lo) * (pop - 2)
        for (i = 2; i <= 10; i++) d[i] = (v[files[2], i] - v[files[1], i]) / children
        printf "%s, generations %d to %d, per child (%d children):\n", metric, lo, hi, children
        printf "  instructions            %9.0f\n", d[2]
        printf "  L1 data misses          %9.0f\n", d[6] + d[9]
        printf "  last-level misses       %9.0f", d[4] + d[7] + d[10]
        printf "  (data %.0f read, %.0f written; %.0f fetching code)\n",
            d[7], d[10], d[4]
    }' "$tmp/$lo.out" "$tmp/$hi.out"
