#!/usr/bin/env bash
# Bounded fuzzing of the pipeline and the C ABI (fuzz/fuzz_targets/pipeline.rs) with
# cargo-fuzz / libFuzzer on the nightly toolchain.
#
#   scripts/fuzz.sh 60            # fuzz for 60 s (default 60); FUZZ_JOBS=4 for 4 processes
#
# Exit status non-zero when the fuzzer finds a crash (panic, failed assertion,
# sanitizer report); the reproducer is written to fuzz/artifacts/pipeline/ and can be
# replayed with `cargo +nightly fuzz run pipeline fuzz/artifacts/pipeline/<file>`.
# The corpus (fuzz/corpus/pipeline, not committed) grows across runs on one machine;
# fuzz/regressions holds the committed reproducers of past findings.
set -euo pipefail
seconds=${1:-60}
jobs=${FUZZ_JOBS:-1}
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root/fuzz"

if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz.sh: the nightly toolchain is required (rustup toolchain install nightly)" >&2
  exit 1
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "fuzz.sh: installing cargo-fuzz" >&2
  cargo install cargo-fuzz --locked --quiet
fi
mkdir -p corpus/pipeline
args=(-max_total_time="$seconds" -max_len=8192 -print_final_stats=1)
if [ "$jobs" -gt 1 ]; then
  args+=(-fork="$jobs")
fi
start=$(date +%s)
status=0
# fuzz/regressions: committed inputs that once failed (read as seeds, never written).
cargo +nightly fuzz run pipeline corpus/pipeline regressions -- "${args[@]}" || status=$?
echo "fuzz.sh: fuzzed for $(( $(date +%s) - start )) s with $jobs process(es), exit $status"
exit "$status"
