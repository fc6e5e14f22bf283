#!/usr/bin/env bash
# Reruns the figures of docs/BENCHMARKS.md with their peers in the same run.
#
# Usage: benches/figures.sh [TETRALOD_BINARY] [OUT_DIR]
#   TETRALOD_BINARY  default target/release/tetralod (cargo build --release -p tetralod-cli)
#   OUT_DIR          default bench-figures/ (JSON per figure, plus the stores and raw files made)
# Needs: python3 with vtk, PyWavelets and numpy (pip install vtk PyWavelets numpy), zstd.
# Set LARGE=1 to add the 512³ mixing layer (streamed encode, refinement from disk).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-target/release/tetralod}
OUT=${2:-bench-figures}
mkdir -p "$OUT"
MNI=tests/data/mni152_t1_2009a_1mm.nii.gz
wall() { # wall seconds of a whole command
  local t0 t1
  t0=$(date +%s.%N); "$@" >/dev/null 2>&1; t1=$(date +%s.%N)
  echo "$t1 - $t0" | bc -l
}

echo "== tetralod bench (MNI iso 80, Marschner–Lobb 256³ iso 0.5; 300-frame orbits)"
"$BIN" bench "$MNI" --iso 80 --frames 300 --json > "$OUT/bench_mni.json"
"$BIN" bench --synthetic marschner-lobb:256 --iso 0.5 --frames 300 --json > "$OUT/bench_ml256.json"

echo "== whole-process encode (store written, default options)"
{
  echo "{\"mni_encode_s\": $(wall "$BIN" encode "$MNI" -o "$OUT/mni.tlod"),"
  echo " \"mni_encode_integer_s\": $(wall "$BIN" encode "$MNI" --integer -o "$OUT/mni_int.tlod"),"
  echo " \"ml256_encode_s\": $(wall "$BIN" encode --synthetic marschner-lobb:256 -o "$OUT/ml256.tlod"),"
  echo " \"mni_store_bytes\": $(stat -c %s "$OUT/mni.tlod"),"
  echo " \"mni_integer_store_bytes\": $(stat -c %s "$OUT/mni_int.tlod")}"
} > "$OUT/encode.json"

echo "== store size against zstd -3 of the raw input"
python3 - "$MNI" "$OUT/mni.raw" <<'PY'
import gzip, struct, sys
raw = gzip.decompress(open(sys.argv[1], "rb").read())
offset = int(struct.unpack("<f", raw[108:112])[0])
open(sys.argv[2], "wb").write(raw[offset:])
PY
zstd -q -3 -f "$OUT/mni.raw" -o "$OUT/mni.raw.zst"
echo "{\"mni_raw_bytes\": $(stat -c %s "$OUT/mni.raw"), \"mni_zstd3_bytes\": $(stat -c %s "$OUT/mni.raw.zst")}" > "$OUT/zstd.json"

echo "== adaptive frames and uniform extraction, whole process"
{
  echo "{\"mni_extract_full_s\": $(wall "$BIN" extract "$OUT/mni.tlod" --iso 80 -o "$OUT/mni_full.ply"),"
  echo " \"mni_extract_iso_tau1_s\": $(wall "$BIN" extract "$OUT/mni.tlod" --iso 80 --view iso -o "$OUT/mni_iso.ply")}"
} > "$OUT/extract.json"

echo "== Table 1 (MNI, K = 5)"
"$BIN" rms "$MNI" --octaves 5 --json > "$OUT/table1_mni.json"

echo "== peers: PyWavelets wavedecn and VTK Flying Edges (MNI, Marschner–Lobb 256³)"
python3 benches/peers.py --json > "$OUT/peers.json"

if [ "${LARGE:-0}" = 1 ]; then
  echo "== 512³ mixing layer: streamed integer encode, cold adaptive frame from disk, VTK on the raw file"
  "$BIN" synth mixing --dims 512,512,512 -o "$OUT/mixing512.raw" >/dev/null 2>&1
  RAW=(--dims 512,512,512 --type u8)
  {
    echo "{\"encode_streamed_integer_s\": $(wall "$BIN" encode "$OUT/mixing512.raw" "${RAW[@]}" --integer --streaming -o "$OUT/mixing512.tlod"),"
    echo " \"zstd3_raw_s\": $(wall zstd -q -3 -f "$OUT/mixing512.raw" -o "$OUT/mixing512.raw.zst"),"
    echo " \"store_bytes\": $(stat -c %s "$OUT/mixing512.tlod"),"
    echo " \"extract_iso_tau1_disk_s\": $(wall "$BIN" extract "$OUT/mixing512.tlod" --iso 127.5 --view iso --cache-mb 256 -o "$OUT/mixing512_iso.ply")}"
  } > "$OUT/mixing512.json"
  "$BIN" extract "$OUT/mixing512.tlod" --iso 127.5 --view iso --cache-mb 256 --json -o "$OUT/mixing512_iso.ply" > "$OUT/mixing512_extract.json" 2>/dev/null
  python3 benches/peers.py --json --raw "$OUT/mixing512.raw" --dims 512,512,512 --iso 127.5 > "$OUT/peers_mixing512.json"
fi
echo "figures in $OUT/"
