#!/bin/bash
# Encode CPU time and file size of two mdtcodec builds side by side, in one run: every shared
# 3-D volume at three L-infinity bounds, default options, one thread (-T 1). The two builds
# alternate, REPS times each (default 5), and the median CPU time (user + sys, process start
# and file I/O included) of each is printed. For before/after figures of an encoder change
# that should leave files alone (README: the order-1 rANS screen):
#   git worktree add /tmp/old OLD_COMMIT && cmake -S /tmp/old -B /tmp/old/build -DCMAKE_BUILD_TYPE=Release
#   cmake --build /tmp/old/build --target mdtcodec -j2
#   bench/compare_speed.sh /tmp/old/build/bin/mdtcodec build/bin/mdtcodec
# Prints: volume, bound (σ), bytes with A, bytes with B, median CPU s with A, with B, B / A;
# then the median of the B / A time ratios. Exits 1 if any file differs in size (the sizes are
# printed either way).
set -euo pipefail
A=${1:?usage: compare_speed.sh MDTCODEC_A MDTCODEC_B [DATA_DIR]}
B=${2:?usage: compare_speed.sh MDTCODEC_A MDTCODEC_B [DATA_DIR]}
DATA=${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}
REPS=${REPS:-5}
[ -d "$DATA" ] || { echo "compare_speed: no data directory $DATA" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cpu() {  # user + sys seconds of one compress
  /usr/bin/time -f "%U %S" -o "$tmp/t" "$1" compress --norm inf --error "$2" -T 1 -q "$3" "$4" >/dev/null 2>&1
  awk '{ printf "%.3f\n", $1 + $2 }' "$tmp/t"
}
median() { sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }
differ=0
: > "$tmp/ratios"
for hdr in "$DATA"/*.nhdr; do
  v=$(basename "$hdr" .nhdr)
  [ "$(awk -F': *' 'tolower($1) == "dimension" { print $2 }' "$hdr")" = 3 ] || continue
  for e in 0 0.01 0.1; do
    : > "$tmp/ta"; : > "$tmp/tb"
    for _ in $(seq "$REPS"); do
      cpu "$A" "$e" "$hdr" "$tmp/a.mdt" >> "$tmp/ta"
      cpu "$B" "$e" "$hdr" "$tmp/b.mdt" >> "$tmp/tb"
    done
    a=$(stat -c %s "$tmp/a.mdt"); b=$(stat -c %s "$tmp/b.mdt")
    [ "$a" = "$b" ] || differ=1
    ta=$(median < "$tmp/ta"); tb=$(median < "$tmp/tb")
    awk -v v="$v" -v e="$e" -v a="$a" -v b="$b" -v ta="$ta" -v tb="$tb" \
      'BEGIN { printf "%-16s %5s %9d %9d %7.3f %7.3f %.3f\n", v, e, a, b, ta, tb, tb / ta }'
    awk -v ta="$ta" -v tb="$tb" 'BEGIN { printf "%.4f\n", tb / ta }' >> "$tmp/ratios"
  done
done
echo "median B / A CPU time: $(median < "$tmp/ratios")"
[ "$differ" = 0 ] || { echo "compare_speed: some files differ in size" >&2; exit 1; }
