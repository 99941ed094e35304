# traction — the two commands of the README:
#   make demo   set everything up (venv, Rust extension, dependencies) and run the main job
#   make test   run the whole test suite (Rust + Python + linters)
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
OUT ?= out
STAMP := $(VENV)/.traction-built
# The extension's sources (crates/traction-m4 is the M4 harness, not part of the extension).
RUST_SRC := $(shell find crates -path crates/traction-m4 -prune -o \( -name '*.rs' -o -name 'Cargo.toml' \) -print) \
  $(wildcard python/traction/scenarios/*.toml) Cargo.toml pyproject.toml

.PHONY: setup lock demo test test-rust test-nostd check-header test-m4 fuzz test-python lint bench clean regen-golden

setup: $(STAMP)

# The Python dependencies come from the committed lock (exact versions and hashes, every
# Python >= 3.10; `make lock` refreshes it from pyproject.toml's ranges), installed by the
# venv's own pip; maturin (in the lock) then builds the extension in place.
$(STAMP): $(RUST_SRC) requirements.lock
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check --require-hashes -r requirements.lock
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH \
	  $(VENV)/bin/maturin develop --release -q
	$(PY) -m pip check -q
	@touch $(STAMP)

# Re-resolve requirements.lock from pyproject.toml (ranges; extras dev, logs and cluster:
# Ray, which the fleet tests run on) for every Python >= 3.10 and platform, with hashes;
# commit the result.
UV_VERSION ?= 0.13.15
lock:
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q "uv==$(UV_VERSION)"
	$(VENV)/bin/uv pip compile pyproject.toml --extra dev --extra logs --extra cluster --universal \
	  --python-version 3.10 --generate-hashes --upgrade -o requirements.lock
	$(VENV)/bin/uv pip compile pyproject.toml --extra bench -c requirements.lock --universal \
	  --python-version 3.10 --generate-hashes -o requirements-bench.lock

demo: setup
	$(PY) -m traction demo --out $(OUT)/demo
	$(PY) -m traction table2 --runs 11 --out $(OUT)/table2
	$(PY) -m traction compare --runs 11 --out $(OUT)/compare

test: setup lint test-rust test-nostd check-header test-m4 test-python

lint:
	cargo fmt --all --check
	cargo fmt --manifest-path crates/traction-nostd-check/Cargo.toml --check
	cargo clippy --workspace --all-targets -- -D warnings
	cargo clippy -p traction-core --features f32 --all-targets -- -D warnings
	cargo clippy -p traction-core --features serde --all-targets -- -D warnings
	cargo clippy -p traction-ffi --features traction-core/f32 -- -D warnings  # f32: the tr_vehicle storage assert
	cargo clippy $(NOSTD) -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc -q --no-deps -p traction-core -p traction-sim -p traction-ffi
	$(VENV)/bin/ruff check python tests scripts benchmarks
	$(VENV)/bin/ruff format --check python tests scripts benchmarks

test-rust:
	cargo test --workspace
	cargo test -p traction-core --features f32

# The core builds as a no_std staticlib with no allocator and panic=abort: any use of
# std or alloc in traction-core fails to link (crates/traction-nostd-check).
NOSTD := --manifest-path crates/traction-nostd-check/Cargo.toml --target-dir target/nostd
test-nostd:
	cargo rustc $(NOSTD) --release --crate-type staticlib -- -C panic=abort
	cargo rustc $(NOSTD) --release --crate-type staticlib --features traction-core/f32 -- -C panic=abort

# The committed C header must equal cbindgen's output (the C ABI cannot drift silently).
check-header:
	scripts/check_header.sh

# The core built for the Cortex-M4F in f32, the golden vectors replayed on QEMU's
# emulated board (crates/traction-m4, scripts/m4.py); skipped with a message when
# qemu-system-arm or the thumbv7em-none-eabihf target is missing.
test-m4:
	$(PYTHON) scripts/m4.py test

# Bounded fuzzing of the pipeline and the C ABI (cargo-fuzz, nightly); CI runs 60 s.
fuzz:
	scripts/fuzz.sh $${FUZZ_SECONDS:-60}

test-python: setup
	$(PY) -m pytest -q tests/python

bench: setup
	$(PY) -m pip install -q --require-hashes -r requirements-bench.lock  # filterpy, MuJoCo: the yardsticks
	$(PY) benchmarks/bench.py --out docs/benchmarks.md
	$(PY) scripts/m4.py bench --out docs/benchmarks_m4.md --page docs/benchmarks.md

clean:
	rm -rf $(VENV) target $(OUT)

regen-golden: setup
	$(PY) scripts/regen_change_indication.py
