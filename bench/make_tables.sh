#!/usr/bin/env bash
# `make tables`: regenerate bench/results/ from scratch — the paper's Tables 2 and 3, Figure 5,
# rate-distortion against gzip / zstd / zfp, encode/decode speed and the 4-D comparison —
# on ../shared/data plus generated volumes, using only the public tools (mdtcodec, mdtrender)
# and the zfp, zstd, gzip and gnuplot command-line programs; the last sections run in-memory
# benchmarks of build/bin/mdt_bench: "library" the speed table (--benchmark_filter=BM_Speed),
# "random" the region reads and page costs (--benchmark_filter='BM_Codec_Page(Cost|HeightSweep)/');
# "corners", "slices" and "aligned" run bench/corner_reads.py, bench/slice_reads.py and
# bench/aligned_reads.py (region and time-step reads through the command line; the last compares
# the centred tree with the plain one); "lz" runs bench/orthant_lz.py (what splitting a volume
# into halves and orthants costs xz -9e, no mdt involved); "zoom" runs bench/zoom_reads.py (what a
# zoomed mdtrender frame decodes: the camera's clipping at work); "scaled" runs
# bench/scaled_floats.py (float32 copies of the integer volumes, lossless); "decimals" runs
# bench/decimal_text.py (volumes through three-decimal text, whose "-0.000" are -0, lossless).
#
# Usage: bench/make_tables.sh BUILD_DIR
# Environment (optional):
#   MDT_DATA   shared volumes (default: <repo>/../shared/data)
#   MDT_WORK   scratch directory (default: <repo>/out/tables; wiped at the start)
#   MDT_REPS   repetitions of every timed figure, reported as the median (default 3, min 3)
#   MDT_JOBS   parallel jobs for the untimed sections (default: nproc, at most 2)
#   MDT_SECTIONS  subset to run, e.g. "prepare rd" (default: all; results are not wiped then)
#   MDT_OLD_MDTCODEC  an older mdtcodec: sections "scaled" (one from before the scaled codec) and
#                     "decimals" (one from before its Signed_Zero) add its column
set -euo pipefail
if [ $# -ne 1 ]; then
  echo "usage: bench/make_tables.sh BUILD_DIR" >&2
  exit 1
fi
die() { echo "make_tables: error: $*" >&2; exit 2; }
[ -d "$1" ] || die "build directory '$1' does not exist; run 'make build' first"
BUILD="$(cd "$1" && pwd)"
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
cd "$ROOT"

DATA="${MDT_DATA:-$ROOT/../shared/data}"
[ -d "$DATA" ] || die "shared data directory '$DATA' is missing (expected ../shared/data next to the repository, with the *.nhdr/*.raw volumes; see its README)"
DATA="$(cd "$DATA" && pwd)"
ls "$DATA"/*.nhdr >/dev/null 2>&1 || die "no *.nhdr volumes in '$DATA'"
for v in neghip hydrogen headsq_quarter; do
  [ -f "$DATA/$v.nhdr" ] || die "'$DATA/$v.nhdr' is missing (used by the rate-distortion and importance tables)"
done

for t in "$BUILD/bin/mdtcodec" "$BUILD/bin/mdtrender"; do
  [ -x "$t" ] || die "$t is missing; run 'make build' first"
done
for t in zfp zstd gzip gnuplot python3; do
  command -v "$t" >/dev/null || die "'$t' is not installed; run './scripts/install-deps.sh --tables'"
done
gnuplot -e 'set terminal pngcairo' >/dev/null 2>&1 || die "gnuplot has no pngcairo terminal"

WORK="${MDT_WORK:-$ROOT/out/tables}"
RESULTS="$ROOT/bench/results"
REPS="${MDT_REPS:-3}"
[ "$REPS" -ge 3 ] || die "MDT_REPS must be at least 3 (figures are medians of repeated runs)"
NPROC="$(nproc)"
JOBS="${MDT_JOBS:-$(( NPROC < 2 ? NPROC : 2 ))}"
SECTIONS="${MDT_SECTIONS:-prepare table2 fourd rd fig5 table3 speed library random corners slices aligned lz zoom scaled decimals}"
export MDT_BUILD="$BUILD" MDT_DATA="$DATA" MDT_WORK="$WORK" MDT_RESULTS="$RESULTS" \
       MDT_REPS="$REPS" MDT_JOBS="$JOBS"
NICE=()
# Be kind to the other users of the machine; the timed figures are ratios within one run.
command -v nice >/dev/null && NICE=(nice -n "${MDT_NICE:-5}")

if [ -z "${MDT_SECTIONS:-}" ]; then
  rm -rf "$WORK" "$RESULTS"
fi
mkdir -p "$WORK/commands" "$RESULTS"

# Smoke test of the tools before spending minutes on them: a lossless round trip.
SMOKE="$WORK/smoke"
mkdir -p "$SMOKE"
"$BUILD/bin/mdtcodec" synth blobs "$SMOKE/b.nhdr" --size 16 -q \
  && "$BUILD/bin/mdtcodec" compress "$SMOKE/b.nhdr" "$SMOKE/b.mdt" -q \
  && "$BUILD/bin/mdtcodec" compare "$SMOKE/b.nhdr" "$SMOKE/b.mdt" --json | grep -q '"identical": true' \
  || die "smoke test failed: '$BUILD/bin/mdtcodec' cannot round-trip a 16^3 volume (stale or broken build? try 'make clean build')"
rm -rf "$SMOKE"
: > "$WORK/timings.txt"
: > "$WORK/cputimes.txt"
# The commit (and modified files) the binaries are built from, before the long run starts:
# other people may commit while it runs.
{ git rev-parse HEAD 2>/dev/null || echo unknown; git status --porcelain --untracked-files=no 2>/dev/null || true; } \
  > "$WORK/run_commit.txt"
T_ALL=$(date +%s.%N)
for s in $SECTIONS; do
  echo "make_tables: $s ..." >&2
  : > "$WORK/commands/$s.txt"
  t0=$(date +%s.%N)
  if [ "$s" = library ]; then  # in-memory library speed (mdt_bench BM_Speed): speed_library.md
    "${NICE[@]}" python3 "$ROOT/bench/tables/speed_library.py" "$BUILD" || die "section '$s' failed"
  elif [ "$s" = random ]; then  # region reads and page costs (mdt_bench BM_Codec_Page*): random_access.md
    "${NICE[@]}" python3 "$ROOT/bench/tables/random_access.py" "$BUILD" || die "section '$s' failed"
  elif [ "$s" = corners ]; then  # every 1/8 region's read per page height: corner_reads*.md
    { MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/corner_reads.py" "$BUILD" --write >/dev/null &&
      MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/corner_reads.py" "$BUILD" --synthetic --write >/dev/null; } \
      || die "section '$s' failed"
  elif [ "$s" = aligned ]; then  # the centred tree against the plain one: aligned_reads*.md
    { MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/aligned_reads.py" "$BUILD" --write >/dev/null &&
      MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/aligned_reads.py" "$BUILD" --synthetic --write >/dev/null; } \
      || die "section '$s' failed"
  elif [ "$s" = lz ]; then  # what splitting a volume costs xz -9e: orthant_lz.md
    MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/orthant_lz.py" --write >/dev/null || die "section '$s' failed"
  elif [ "$s" = scaled ]; then  # float copies of integer volumes: scaled_floats.md
    MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/scaled_floats.py" "$BUILD" ${MDT_OLD_MDTCODEC:+--old "$MDT_OLD_MDTCODEC"} \
      --write 2>/dev/null || die "section '$s' failed"
  elif [ "$s" = decimals ]; then  # volumes through decimal text: decimal_text.md
    MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/decimal_text.py" "$BUILD" ${MDT_OLD_MDTCODEC:+--old "$MDT_OLD_MDTCODEC"} \
      --write 2>/dev/null || die "section '$s' failed"
  elif [ "$s" = zoom ]; then  # close-up views: zoom_reads.md
    MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/zoom_reads.py" "$BUILD" --write >/dev/null || die "section '$s' failed"
  elif [ "$s" = slices ]; then  # 3-D views of a 4-D series: slice_reads.md
    MDT_SECTION=$s "${NICE[@]}" python3 "$ROOT/bench/slice_reads.py" "$BUILD" --write >/dev/null \
      || die "section '$s' failed"
  else
    "${NICE[@]}" python3 "$ROOT/bench/tables/tables.py" "$s" \
      || die "section '$s' failed"
  fi
  t1=$(date +%s.%N)
  dt=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')
  echo "$s $dt" >> "$WORK/timings.txt"
  echo "make_tables: $s done in $dt s" >&2
done
T_END=$(date +%s.%N)
TOTAL=$(awk -v a="$T_ALL" -v b="$T_END" 'BEGIN { printf "%.1f", b - a }')
echo "total $TOTAL" >> "$WORK/timings.txt"
python3 "$ROOT/bench/tables/readme.py" || die "writing README.md failed"
echo "make_tables: bench/results/ written in $TOTAL s" >&2
