#!/usr/bin/env bash
# Runs every fuzz target (or those named) for SECONDS each on the seed
# corpus (fuzz/corpus; what the run adds goes to target/fuzz-corpus) and prints, per target, the
# executions, the corpus size and any findings (crash files in
# fuzz/artifacts/TARGET). Needs nightly and cargo-fuzz:
#   cargo install cargo-fuzz; python3 fuzz/seeds.py target/release/tetralod
#   fuzz/run.sh 600 [TARGET …]
# FUZZ_SANITIZER=none builds without AddressSanitizer: the readers hold no
# unsafe code, and without its shadow memory an input costs a third.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:?usage: fuzz/run.sh SECONDS [TARGET …]}
shift
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(nrrd metaimage vtk vti pvti npy mrc nifti tiff dicom zarr raw store camera_json flight_path viewer_script ply)
# The harnesses write each input to a scratch file: in memory where there is
# a tmpfs.
if [ -z "${TMPDIR:-}" ] && [ -d /dev/shm ]; then export TMPDIR=/dev/shm; fi
san=${FUZZ_SANITIZER:-address}
cargo +nightly fuzz build -O -s "$san" >/dev/null 2>&1 || cargo +nightly fuzz build -O -s "$san"
printf '%-12s %12s %8s %8s\n' target executions corpus findings
for t in "${targets[@]}"; do
  work="${CARGO_TARGET_DIR:-target}/fuzz-corpus/$t"
  mkdir -p "corpus/$t" "artifacts/$t" "$work"
  log=$(mktemp)
  cargo +nightly fuzz run -O -s "$san" "$t" "$work" "corpus/$t" -- -max_total_time="$secs" \
    -print_final_stats=1 -rss_limit_mb=4096 -timeout=10 >"$log" 2>&1 || true
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
  found=$(find "artifacts/$t" -type f | wc -l)
  printf '%-12s %12s %8s %8s\n' "$t" "$execs" "$(ls "$work" | wc -l)" "$found"
  if [ "$found" -gt 0 ]; then grep -m3 -E 'panicked|ERROR|SUMMARY' "$log" | sed 's/^/    /'; fi
  rm -f "$log"
done
