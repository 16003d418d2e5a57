#!/bin/bash
# File sizes of two mdtcodec builds side by side, on the shared volumes at three L-infinity
# bounds and two page heights (0 = automatic, 4 = 16^3 pages), default options otherwise.
# Used for before/after figures of a codec change (README: counted adaptation):
#   git worktree add /tmp/old OLD_COMMIT && cmake -S /tmp/old -B /tmp/old/build -DCMAKE_BUILD_TYPE=Release
#   cmake --build /tmp/old/build --target mdtcodec -j2
#   bench/compare_sizes.sh /tmp/old/build/bin/mdtcodec build/bin/mdtcodec
# Prints: volume, bound (σ), page height, bytes with A, bytes with B, B / A.
set -euo pipefail
A=${1:?usage: compare_sizes.sh MDTCODEC_A MDTCODEC_B [DATA_DIR]}
B=${2:?usage: compare_sizes.sh MDTCODEC_A MDTCODEC_B [DATA_DIR]}
DATA=${3:-$(cd "$(dirname "$0")/../.." && pwd)/shared/data}
[ -d "$DATA" ] || { echo "compare_sizes: no data directory $DATA" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for v in ironProt neghip bolt hydrogen headsq_quarter HeadMRVolume; do
  for e in 0 0.01 0.1; do
    for ph in 0 4; do
      "$A" compress --error "$e" --page-height "$ph" "$DATA/$v.nhdr" "$tmp/a.mdt" >/dev/null 2>&1
      "$B" compress --error "$e" --page-height "$ph" "$DATA/$v.nhdr" "$tmp/b.mdt" >/dev/null 2>&1
      a=$(stat -c %s "$tmp/a.mdt"); b=$(stat -c %s "$tmp/b.mdt")
      awk -v v="$v" -v e="$e" -v ph="$ph" -v a="$a" -v b="$b" \
        'BEGIN { printf "%-15s %5s %2s %9d %9d %.4f\n", v, e, ph, a, b, b / a }'
    done
  done
done
