#!/usr/bin/env bash
# `make demo`: a tour of mdt on a synthetic volume, using only the mdtcodec tool.
#   1. write a Marschner-Lobb 64^3 f32 volume into out/demo/
#   2. build its full BON tree with each model: nodes, depth and nodal error per level
#   3. compress it with each model at error 0, 1 % and 5 % of sigma (L2 bound, as the paper)
#   4. print the paper's Table 2 for it (paper accounting and real file bytes)
#   5. decode one file, compare it with the original, and verify every file written
#   5b. a label map: the context sample codec against zstd and LZMA2 (--codec plain)
# Usage: scripts/demo.sh BUILD_DIR
set -euo pipefail
if [ $# -ne 1 ]; then
  echo "usage: scripts/demo.sh BUILD_DIR" >&2
  exit 1
fi
BUILD="$(cd "$1" && pwd)"
cd "$(dirname "$0")/.."
MDTCODEC="$BUILD/bin/mdtcodec"
if [ ! -x "$MDTCODEC" ]; then
  echo "demo: $MDTCODEC is missing; run 'make build' first" >&2
  exit 1
fi
OUT=out/demo
mkdir -p "$OUT"
VOL="$OUT/marschner-lobb-64.nhdr"
MODELS=(mean voxel-linear cell-linear)
ERRORS=(0 0.01 0.05)
section() { printf '\n== %s\n' "$*"; }
SECONDS=0
trap 'rc=$?; [ $rc -eq 0 ] && printf "\ndemo: done in %d s; files in %s/\n" "$SECONDS" "$OUT"; exit $rc' EXIT

section "1. Synthetic volume: Marschner-Lobb test signal, 64^3 f32 -> $VOL"
"$MDTCODEC" synth marschner-lobb "$VOL" --size 64 --type f32
"$MDTCODEC" info "$VOL"

section "2. Full BON tree per model: nodes and L2 nodal error (data units) per level"
for m in "${MODELS[@]}"; do
  "$MDTCODEC" tree "$VOL" --model "$m"
  echo
done

section "3. Compress with each model at error 0, 1 %, 5 % of sigma (L2 bound)"
for m in "${MODELS[@]}"; do
  for e in "${ERRORS[@]}"; do
    "$MDTCODEC" compress "$VOL" "$OUT/ml64-$m-e$e.mdt" --model "$m" --error "$e" --norm 2
  done
done 2>&1

section "4. Table 2 for this volume (mdtcodec report)"
"$MDTCODEC" report "$VOL"

section "5. Decode one file, compare it with the original, verify every file"
"$MDTCODEC" info "$OUT/ml64-voxel-linear-e0.05.mdt"
"$MDTCODEC" decompress "$OUT/ml64-voxel-linear-e0.05.mdt" "$OUT/ml64-voxel-linear-e0.05.decoded.nhdr" 2>&1
"$MDTCODEC" compare "$VOL" "$OUT/ml64-voxel-linear-e0.05.decoded.nhdr"
"$MDTCODEC" check "$OUT"/*.mdt

section "5b. A segmentation-like label map (96^3 u8), lossless: plain codecs (zstd, LZMA2) vs auto (context codec)"
"$MDTCODEC" synth labels "$OUT/labels-96.nhdr" --size 96 --type u8
"$MDTCODEC" compress "$OUT/labels-96.nhdr" "$OUT/labels-96-plain.mdt" --codec plain 2>&1
"$MDTCODEC" compress "$OUT/labels-96.nhdr" "$OUT/labels-96.mdt" 2>&1
"$MDTCODEC" info "$OUT/labels-96.mdt" | grep -E '^(codec_mix|ratio|bits_per_sample):'
"$MDTCODEC" check "$OUT/labels-96.mdt" "$OUT/labels-96-plain.mdt"

# Rendering steps are appended below this line (the EXIT trap prints the closing line).

MDTRENDER="$BUILD/bin/mdtrender"
if [ -x "$MDTRENDER" ]; then
  section "6. Render straight from the compressed file: error 0, and the cut that reaches image error level 2"
  IMG_IN="$OUT/ml64-cell-linear-e0.mdt"
  "$MDTRENDER" "$IMG_IN" -o "$OUT/render-error0.png" --size 512
  # The sweep finds, for this file and view, the largest threshold whose image is still at level 2.
  "$MDTRENDER" sweep "$IMG_IN" --size 256 --json > "$OUT/sweep.json"
  L2=$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(next(l["error"] for l in d["levels"] if l["level"]==2))' "$OUT/sweep.json")
  "$MDTRENDER" "$IMG_IN" -o "$OUT/render-level2.png" --size 512 --error "$L2"
  echo "level-2 threshold: $L2 x sigma"
  "$MDTRENDER" diff "$OUT/render-error0.png" "$OUT/render-level2.png"
  "$MDTRENDER" sweep "$IMG_IN" --size 256
  # A close-up: nodes whose projection misses the image are clipped (fewer nodes drawn, and
  # the pages below them are never decoded; compare with the first render's line).
  "$MDTRENDER" "$IMG_IN" -o "$OUT/render-zoom4.png" --size 512 --zoom 4 --focus 16,16,16
fi
