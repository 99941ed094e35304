#!/usr/bin/env bash
# Regenerate crates/traction-ffi/include/traction.h with cbindgen and fail if it
# differs from the file in the work tree (in CI's clean clone: the committed one),
# i.e. when the C ABI changed without the header.
#
#   scripts/check_header.sh          # check (exit 1 and show the diff on drift)
#   scripts/check_header.sh --write  # regenerate in place
#
# cbindgen is pinned (its output format changes between versions); it is installed
# with `cargo install cbindgen --locked` when missing or of another version.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
version=0.29.4
crate=crates/traction-ffi
header=$crate/include/traction.h

if ! command -v cbindgen >/dev/null 2>&1 || [ "$(cbindgen --version)" != "cbindgen $version" ]; then
  echo "check_header.sh: installing cbindgen $version" >&2
  cargo install cbindgen --locked --version "$version" --quiet
fi

tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
(cd "$crate" && cbindgen --quiet --config cbindgen.toml --crate traction-ffi --output "$tmp")

if [ "${1:-}" = "--write" ]; then
  cp "$tmp" "$header"
  echo "wrote $header"
  exit 0
fi
if ! diff -u "$header" "$tmp"; then
  echo "check_header.sh: $header is out of date: run scripts/check_header.sh --write" >&2
  exit 1
fi
echo "check_header.sh: $header is up to date"
