//! Benchmark programs of `make bench` (see `python/traction/bench.py`).
#![deny(missing_docs)]
