"""The core on its embedded target (issue 12 §4): traction-core built for the
Cortex-M4F (``thumbv7em-none-eabihf``) in f32 and run on QEMU's emulated board
(``-machine mps2-an386``, semihosting), by the harness ``crates/traction-m4``::

    python scripts/m4.py test     # make test-m4: the golden vectors on the M4, pass/fail
    python scripts/m4.py bench    # make bench: flash, RAM, instructions per wheel-step

``test`` needs ``qemu-system-arm`` (Debian package) and the Rust target
(``rustup target add thumbv7em-none-eabihf``); without either it prints why it
skips and exits 0 (1 with ``TRACTION_M4_REQUIRED=1``, which ``.ci/run`` sets after
installing both). It checks the harness's formatting and clippy, builds
``m4-golden`` (the golden inputs embedded by its build.rs), runs it on the
emulated board and compares every output it prints (raw f32 bits) with the f64
reference of ``tests/golden/pipeline_vectors.csv``:

* reals: ``|got - want| <= TOL_F32 * scale``, ``scale`` the largest |value| of
  that output over the case (f32's error is relative to the signal's magnitude,
  not to each sample: a value crossing zero has no relative accuracy); NaN where
  NaN is expected;
* integers (detector state, state change, flags): exactly;
* the M4's output lines are bit-identical to the host's f32 build of the same
  replay (``examples/host.rs``): the target adds nothing to the f32 rounding.

``bench`` measures, for the core as it is (f32, and f64 for comparison; a variant
with ``crates/traction-m4/variants/NAME.patch`` files measures a change on a copy
of the core in a temporary folder, without making it):
flash (``.text + .rodata + .data`` of ``m4-footprint`` minus ``m4-empty``, by GNU
``size -A``), one wheel's state (``size_of::<Pipeline>()`` printed on the target),
instructions per wheel-step on the emulated M4 (QEMU's ``-singlestep -d
exec,nochain`` log: one line per executed instruction, counted between the markers
``m4_begin``/``m4_end`` around each step, minus an empty bracket), a cycle
estimate from the executed instruction mix, and the x86-64 instruction count of
the same steps (callgrind on the host twin). It writes ``docs/benchmarks_m4.md``
and a summary section into ``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CRATE = ROOT / "crates" / "traction-m4"
GOLDEN_CSV = ROOT / "tests" / "golden" / "pipeline_vectors.csv"
TARGET = "thumbv7em-none-eabihf"
TARGET_DIR = ROOT / "target" / "m4"
QEMU = [
    "qemu-system-arm",
    "-cpu",
    "cortex-m4",
    "-machine",
    "mps2-an386",
    "-nographic",
    "-monitor",
    "none",
    "-semihosting-config",
    "enable=on,target=native",
]
OUTPUTS = [
    "theta",
    "omega_measured",
    "omega",
    "ground_speed",
    "alpha",
    "alpha_dot",
    "disturbance",
    "velocity",
    "acceleration",
    "state",
    "state_changed",
    "tracker_torque",
    "traction_torque",
    "torque",
    "voltage",
    "flags",
]
INTEGER_OUTPUTS = {9, 10, 15}
VOLTAGE_LIMIT = 12.0  # both golden cases: the default motor.voltage_limit [V]

#: f32 against the f64 reference: an error up to 1e-4 of the output's scale over
#: the case (docs/benchmarks_m4.md, "Tolerance": measured ≤ 3e-6, ≈ 25 ε_f32;
#: a first-order bound ≈ 2e-5; a 1 % model error moves the outputs by > 1e-2).
TOL_F32 = 1e-4
#: f64 on the M4 (soft-float double): the C replay's criterion, relative to max(1, |want|).
TOL_F64 = 1e-12
#: Steps of each closed-loop recording; x86 and M4 are compared on steps
#: RECORDING_FROM…RECORDING_STEPS as the x86 bench does (its two run lengths).
RECORDING_STEPS = 2500
RECORDING_FROM = 500


class Skip(Exception):
    """A prerequisite is missing (the message says which and how to install it)."""


def run(cmd, **kw) -> subprocess.CompletedProcess:
    kw.setdefault("check", True)
    kw.setdefault("text", True)
    kw.setdefault("capture_output", True)
    return subprocess.run([str(c) for c in cmd], **kw)


def host_triple() -> str:
    out = run(["rustc", "-vV"]).stdout
    return re.search(r"^host:\s*(\S+)", out, re.M).group(1)


def prerequisites() -> None:
    """Raise Skip when qemu-system-arm or the Rust target is missing."""
    if shutil.which("qemu-system-arm") is None:
        raise Skip("qemu-system-arm not found (apt-get install -y qemu-system-arm)")
    try:
        libdir = run(["rustc", "--print", "target-libdir", "--target", TARGET]).stdout.strip()
    except (OSError, subprocess.CalledProcessError) as e:
        raise Skip(f"rustc cannot list the {TARGET} target ({e})") from e
    if not any(Path(libdir).glob("libcore-*.rlib")):
        raise Skip(f"the Rust target {TARGET} is not installed (rustup target add {TARGET})")


# ----------------------------------------------------------------------------- build, run
def cargo(crate: Path, args: list[str], env: dict | None = None) -> None:
    """cargo in the harness's folder (its .cargo/config.toml: target, linker script)."""
    e = dict(os.environ)
    e.update(env or {})
    r = run(["cargo", *args], cwd=crate, env=e, check=False)
    if r.returncode != 0:
        sys.stderr.write(r.stdout + r.stderr)
        raise RuntimeError(f"cargo {' '.join(args)} failed in {crate}")


def build_m4(
    crate: Path, target_dir: Path, f32: bool, stack: bool, recordings: Path | None = None
) -> Path:
    """Build the three M4 programs; returns their folder."""
    feats = [f for f, on in (("f32", f32), ("stack", stack)) if on]
    args = ["build", "--release", "-q", "--bins", "--no-default-features"]
    if feats:
        args += ["--features", ",".join(feats)]
    env = {"CARGO_TARGET_DIR": str(target_dir), "TRACTION_M4_GOLDEN": str(GOLDEN_CSV)}
    if recordings is not None:
        env["TRACTION_M4_RECORDINGS"] = str(recordings)
    else:
        env["TRACTION_M4_RECORDINGS"] = ""
    cargo(crate, args, env)
    return target_dir / TARGET / "release"


def build_host(crate: Path, target_dir: Path, f32: bool, recordings: Path | None = None) -> Path:
    """Build the host twin (examples/host.rs); returns the executable."""
    host = host_triple()
    args = ["build", "--release", "-q", "--example", "host", "--target", host]
    args += ["--no-default-features"] + (["--features", "f32"] if f32 else [])
    env = {"CARGO_TARGET_DIR": str(target_dir), "TRACTION_M4_GOLDEN": str(GOLDEN_CSV)}
    env["TRACTION_M4_RECORDINGS"] = str(recordings) if recordings is not None else ""
    cargo(crate, args, env)
    return target_dir / host / "release" / "examples" / "host"


def qemu(elf: Path, timeout: float = 600.0, extra: list[str] | None = None) -> str:
    """Boot `elf` on the emulated board; its semihosting stdout. Raises on a non-zero
    exit status (the program exits 1 on a refused configuration or a panic)."""
    r = run([*QEMU, *(extra or []), "-kernel", elf], timeout=timeout, check=False)
    if r.returncode != 0:
        raise RuntimeError(
            f"{elf.name} on QEMU exited {r.returncode}: {(r.stdout + r.stderr)[-2000:]}"
        )
    return r.stdout


# ----------------------------------------------------------------------------- outputs
def parse_output(text: str) -> dict:
    """The lines of `replay` (crates/traction-m4/src/lib.rs): header, steps, digests."""
    res = {"steps": {}, "digests": {}, "headers": [], "lines": []}
    for line in text.splitlines():
        f = line.split()
        if not f:
            continue
        if f[0] == "m4":
            kv = dict(x.split("=", 1) for x in f[1:])
            res["headers"].append(kv)
            res["real"] = kv["real"]
            res["wheel_bytes"] = int(kv["wheel_bytes"])
        elif f[0] == "s":
            res["lines"].append(line)
            case, step = int(f[1]), int(f[2])
            vals: list = []
            for i, v in enumerate(f[3:]):
                if i in INTEGER_OUTPUTS:
                    vals.append(int(v))
                elif len(v) == 8:
                    vals.append(struct.unpack(">f", bytes.fromhex(v))[0])
                else:
                    vals.append(struct.unpack(">d", bytes.fromhex(v))[0])
            if len(vals) != len(OUTPUTS):
                raise ValueError(f"malformed step line: {line!r}")
            res["steps"][(case, step)] = vals
        elif f[0] == "d":
            res["digests"][f[1]] = (int(f[2]), f[3])
            res["lines"].append(line)
        elif line.startswith("stack_bytes="):
            res["stack_bytes"] = int(line.split("=", 1)[1])
        elif line.startswith(("error", "panic")):
            raise RuntimeError(f"the M4 program reported: {line}")
    return res


def golden_rows() -> list[dict]:
    with GOLDEN_CSV.open(newline="") as f:
        return list(csv.DictReader(f))


def compare_golden(got: dict, rows: list[dict], f32: bool = True) -> dict:
    """Every step of the golden vectors against the f64 reference (module docs)."""
    scale: dict = {}
    for r in rows:
        for i, name in enumerate(OUTPUTS):
            w = float(r[name])
            if i not in INTEGER_OUTPUTS and math.isfinite(w):
                key = (r["case"], i)
                scale[key] = max(scale.get(key, 0.0), abs(w))
    worst = {name: 0.0 for i, name in enumerate(OUTPUTS) if i not in INTEGER_OUTPUTS}
    passed = failed = 0
    errors: list[str] = []
    for r in rows:
        key = (int(r["case"]), int(r["step"]))
        vals = got["steps"].get(key)
        bad = []
        if vals is None:
            bad.append("missing from the M4's output")
        else:
            for i, name in enumerate(OUTPUTS):
                g, w = vals[i], float(r[name])
                if i in INTEGER_OUTPUTS:
                    if g != int(w):
                        bad.append(f"{name} {g} (want {int(w)})")
                    continue
                if math.isnan(w) or math.isnan(g):
                    if math.isnan(w) != math.isnan(g):
                        bad.append(f"{name} {g!r} (want {w!r})")
                    continue
                if f32:
                    s = scale[(r["case"], i)]
                    err = abs(g - w) / s if s > 0 else abs(g - w) * math.inf if g != w else 0.0
                    ok = abs(g - w) <= TOL_F32 * s
                else:
                    err = abs(g - w) / max(1.0, abs(w))
                    ok = err <= TOL_F64
                worst[name] = max(worst[name], err)
                if not ok:
                    bad.append(f"{name} {g!r} (want {w!r}, error {err:.2e})")
            v = vals[OUTPUTS.index("voltage")]
            if not (math.isfinite(v) and abs(v) <= VOLTAGE_LIMIT):
                bad.append(f"voltage {v!r} breaks the actuator contract")
        if bad:
            failed += 1
            if len(errors) < 20:
                errors.append(f"case {key[0]} step {key[1]}: " + "; ".join(bad))
        else:
            passed += 1
    return {"passed": passed, "failed": failed, "errors": errors, "worst": worst}


def identical(a: dict, b: dict) -> list[str]:
    """Lines where two replays' outputs differ (step lines and digests)."""
    diffs = [f"{x!r} vs {y!r}" for x, y in zip(a["lines"], b["lines"], strict=False) if x != y]
    if len(a["lines"]) != len(b["lines"]):
        diffs.append(f"{len(a['lines'])} lines vs {len(b['lines'])}")
    return diffs


# ----------------------------------------------------------------------------- test
def cmd_test(_args) -> int:
    try:
        prerequisites()
    except Skip as e:
        if os.environ.get("TRACTION_M4_REQUIRED") == "1":  # .ci/run installs both
            print(f"test-m4: failed: {e} (TRACTION_M4_REQUIRED=1)")
            return 1
        print(f"test-m4: skipped: {e}")
        return 0
    manifest = CRATE / "Cargo.toml"
    r = run(["cargo", "fmt", "--manifest-path", manifest, "--check"], check=False)
    if r.returncode != 0:
        sys.stderr.write(r.stdout + r.stderr)
        print("test-m4: cargo fmt --check failed in crates/traction-m4")
        return 1
    env = {"CARGO_TARGET_DIR": str(TARGET_DIR), "TRACTION_M4_RECORDINGS": ""}
    cargo(CRATE, ["clippy", "-q", "--release", "--bins", "--lib", "--", "-D", "warnings"], env)
    cargo(
        CRATE,
        ["clippy", "-q", "--release", "--example", "host", "--target", host_triple()]
        + ["--", "-D", "warnings"],
        env,
    )
    bins = build_m4(CRATE, TARGET_DIR, f32=True, stack=True)
    version = run(["qemu-system-arm", "--version"]).stdout.splitlines()[0]
    m4 = parse_output(qemu(bins / "m4-golden", timeout=300))
    host = parse_output(run([build_host(CRATE, TARGET_DIR, f32=True)]).stdout)
    rows = golden_rows()
    res = compare_golden(m4, rows)
    for e in res["errors"]:
        print(f"test-m4: {e}")
    worst = max(res["worst"].items(), key=lambda kv: kv[1])
    print(
        f"test-m4: {len(rows)} golden steps replayed on the emulated Cortex-M4F ({version}, "
        f"mps2-an386) in {m4['real']}; largest error {worst[1]:.2g} of the output's scale "
        f"({worst[0]}; tolerance {TOL_F32:.0e}); integers exact"
    )
    print(
        f"test-m4: one wheel's state {m4['wheel_bytes']} bytes, deepest step stack "
        f"{m4.get('stack_bytes', 0)} bytes"
    )
    diffs = identical(m4, host)
    if diffs:
        res["failed"] += 1
        print(f"test-m4: the M4 differs from the host's f32 build in {len(diffs)} line(s):")
        for d in diffs[:5]:
            print(f"  {d}")
    else:
        print("test-m4: the M4's outputs are bit-identical to the host's f32 build")
    if m4["real"] != "f32":
        res["failed"] += 1
        print("test-m4: the M4 build is not f32")
    print(f"test-m4: {res['passed']} passed, {res['failed']} failed")
    return 0 if res["failed"] == 0 and res["passed"] > 0 else 1


# ----------------------------------------------------------------------------- bench
#: (key, label, patches, f32): the core as it is in f32 and in f64. A variant with
#: patches (crates/traction-m4/variants/NAME.patch, applied to a copy of the core) measures
#: a change without making it; the last ones (the hand-written shortcuts removed) were
#: measured, then made: see DELETED.
VARIANTS = [
    ("f32", "f32, as it is", [], True),
    ("f64", "f64 (soft-float double), as it is", [], False),
]


def variant_tree(patches: list[str], work: Path) -> Path:
    """A copy of traction-core and the harness with `patches` applied; returns the
    harness's folder in it. Outside the repository, so that `git apply` patches
    the copy (not the work tree)."""
    for sub in ("traction-core", "traction-m4"):
        shutil.copytree(
            ROOT / "crates" / sub,
            work / "crates" / sub,
            ignore=shutil.ignore_patterns("target", "proptest-regressions"),
        )
    # The core inherits its package fields from the workspace: a root manifest with
    # the real one's [workspace.package] and the core as its only member.
    root = (ROOT / "Cargo.toml").read_text()
    m = re.search(r"^\[workspace\.package\]\n(?:[^\[].*\n?)*", root, re.M)
    (work / "Cargo.toml").write_text(
        '[workspace]\nresolver = "2"\nmembers = ["crates/traction-core"]\n\n'
        + (m.group(0) if m else "")
    )
    for p in patches:
        patch = CRATE / "variants" / f"{p}.patch"
        r = run(["git", "apply", "-p1", patch], cwd=work, check=False)
        if r.returncode != 0:
            raise RuntimeError(f"{patch.name} no longer applies to the core: {r.stderr.strip()}")
    return work / "crates" / "traction-m4"


def record_inputs(out: Path) -> None:
    """The closed-loop recordings (traction-bench's record_inputs) in `out`."""
    run(["cargo", "build", "--release", "-q", "-p", "traction-bench", "--bin", "record_inputs"])
    meta = run(["cargo", "metadata", "--format-version", "1", "--no-deps"], cwd=ROOT).stdout
    m = re.search(r'"target_directory":"([^"]+)"', meta)
    exe = Path(m.group(1) if m else ROOT / "target") / "release" / "record_inputs"
    out.mkdir(parents=True, exist_ok=True)
    for w in ("tethered", "free"):
        (out / f"{w}.csv").write_text(run([exe, RECORDING_STEPS, w]).stdout)


def section_sizes(elf: Path) -> dict[str, int]:
    """Section sizes by GNU `size -A` (binutils reads the ARM ELF)."""
    sizes = {}
    for line in run(["size", "-A", elf]).stdout.splitlines():
        f = line.split()
        if len(f) >= 2 and f[0].startswith(".") and f[1].isdigit():
            sizes[f[0]] = int(f[1])
    return sizes


def flash(sizes: dict[str, int]) -> int:
    return sum(sizes.get(s, 0) for s in (".text", ".rodata", ".data"))


def top_symbols(elf: Path, n: int = 8) -> list[tuple[str, int]]:
    """The largest code and read-only symbols (GNU nm, demangled)."""
    out = run(["nm", "-S", "--size-sort", "-C", elf]).stdout
    rows = []
    for line in out.splitlines():
        m = re.match(r"^[0-9a-f]+ ([0-9a-f]+) ([tTrR]) (.+)$", line)
        if m:
            rows.append((m.group(3), int(m.group(1), 16)))
    return sorted(rows, key=lambda r: -r[1])[:n]


# Cortex-M4 cycles per instruction, upper bounds at zero wait states (Cortex-M4
# TRM r0p1, table 3-1, and FPU table 7-1): ALU 1; loads and stores 2 (neighbours
# pipeline to 1); LDM/STM/PUSH/POP/VLDM/VSTM/VPUSH/VPOP 1 + N; MLA/MLS 2;
# SDIV/UDIV up to 12; VDIV/VSQRT 14; VMLA/VMLS/VFMA… 3; other FPU 1; a taken
# branch or a write to pc 1 + P with P up to 3 (pipeline refill).
REFILL = 3
CONDITIONS = "eq|ne|cs|hs|cc|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le|al"


def _nregs(ops: str) -> int:
    m = re.search(r"\{([^}]*)\}", ops)
    if not m:
        return 1
    n = 0
    for part in m.group(1).split(","):
        part = part.strip()
        r = re.match(r"([rsd])(\d+)\s*-\s*[rsd](\d+)", part)
        k = int(r.group(3)) - int(r.group(2)) + 1 if r else 1
        n += 2 * k if part.startswith("d") else k
    return max(n, 1)


def cycles_of(mnemonic: str, ops: str) -> tuple[int, bool]:
    """(cycles, writes pc) of one instruction (the taken-branch refill is added
    where the trace shows the branch taken)."""
    m = mnemonic.lower().split(".")[0]
    writes_pc = bool(re.search(r"\bpc\b", ops.split(",")[0])) or "pc}" in ops or ", pc}" in ops
    if m in ("vdiv", "vsqrt"):
        return 14, False
    if m in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
        return 3, False
    if m in ("vldm", "vstm", "vpush", "vpop", "vldmia", "vstmia", "vstmdb"):
        return 1 + _nregs(ops), False
    if m in ("vldr", "vstr"):
        return 2, False
    if m == "vmov" and ops.count(",") >= 2:
        return 2, False  # two core registers ↔ two singles or a double
    if m.startswith("v"):
        return 1, False
    if m in ("sdiv", "udiv"):
        return 12, False
    if m in ("mla", "mls"):
        return 2, False
    if m in ("push", "stm", "stmia", "stmdb", "ldm", "ldmia", "ldmdb", "pop"):
        return 1 + _nregs(ops), "pc" in ops and m in ("pop", "ldm", "ldmia", "ldmdb")
    if m in ("ldrd", "strd"):
        return 3, False
    if re.match(r"^(ldr|str)(b|h|sb|sh|ex|exb|exh|t|bt|ht)?$", m):
        return 2, m.startswith("ldr") and writes_pc
    if m in ("tbb", "tbh"):
        return 2, True
    if re.match(rf"^(b|bl|blx|bx|cbz|cbnz)({CONDITIONS})?$", m):
        return 1, True
    return 1, writes_pc and m in ("mov", "add")


def demangle(sym: str) -> str:
    """`a::b` of a legacy-mangled Rust symbol (its last two path segments)."""
    if not sym.startswith("_ZN"):
        return sym
    parts, i = [], 3
    while i < len(sym) and sym[i].isdigit():
        j = i
        while sym[j].isdigit():
            j += 1
        n = int(sym[i:j])
        parts.append(sym[j : j + n])
        i = j + n
    parts = [p for p in parts if not re.fullmatch(r"h[0-9a-f]{16}", p)]
    return "::".join(parts[-2:]).replace("$LT$", "<").replace("$GT$", ">")


def count_instructions(elf: Path, rows_per_set: list[tuple[str, int]]) -> tuple[dict, str]:
    """Run `elf` under QEMU with its per-instruction log streamed through a pipe;
    the instructions, estimated cycles and instructions per function of every
    m4_begin…m4_end window, minus the empty windows the program opens first.
    Returns ({set: [(insns, cycles, {function: insns})]}, the program's stdout)."""
    rfd, wfd = os.pipe()
    with tempfile.TemporaryFile("w+") as out:
        cmd = [*QEMU, "-singlestep", "-d", "in_asm,exec,nochain", "-D", f"/dev/fd/{wfd}"]
        proc = subprocess.Popen(
            [*cmd, "-kernel", str(elf)], stdout=out, stderr=subprocess.STDOUT, pass_fds=(wfd,)
        )
        os.close(wfd)
        # pc → (size, cycles, branch, function)
        insn: dict[str, tuple[int, int, bool, str]] = {}
        marks: dict[str, str] = {}
        pending_sym = None
        windows: list[tuple[int, int, dict]] = []
        n = cyc = 0
        per_fn: dict[str, int] = {}
        inside = False
        prev = None  # (pc int, size, branch) of the last executed instruction
        asm = re.compile(r"^0x([0-9a-f]{8}):\s+((?:[0-9a-f]{4} ?){1,2})\s+(\S+)\s*(.*)$")
        with os.fdopen(rfd, errors="replace") as log:
            for line in log:
                if line.startswith("Trace"):
                    pc = line.split("/", 2)[1]
                    if pc == marks.get("m4_begin"):
                        inside, n, cyc, prev, per_fn = True, 0, 0, None, {}
                        continue
                    if pc == marks.get("m4_end") and inside:
                        windows.append((n, cyc, per_fn))
                        inside = False
                        continue
                    if inside:
                        size, c, branch, fn = insn[pc]
                        ipc = int(pc, 16)
                        if prev is not None and prev[2] and ipc != prev[0] + prev[1]:
                            cyc += REFILL
                        n += 1
                        cyc += c
                        per_fn[fn] = per_fn.get(fn, 0) + 1
                        prev = (ipc, size, branch)
                elif line.startswith("IN: "):
                    pending_sym = line[4:].strip()
                elif line.startswith("0x"):
                    m = asm.match(line)
                    if m:
                        pc = m.group(1)
                        if pending_sym in ("m4_begin", "m4_end") and pending_sym not in marks:
                            marks[pending_sym] = pc
                        size = 2 * len(m.group(2).split())
                        c, branch = cycles_of(m.group(3), m.group(4))
                        insn[pc] = (size, c, branch, demangle(pending_sym or "?"))
                        pending_sym = None
        if proc.wait() != 0:
            out.seek(0)
            raise RuntimeError(f"{elf.name} under QEMU exited {proc.returncode}: {out.read()}")
        out.seek(0)
        stdout = out.read()
    # The windows close with the marker's own entry; an empty bracket counts the
    # marker's body and the call (the same in every window): subtract it.
    empties = windows[:4]
    base = (min(w[0] for w in empties), min(w[1] for w in empties))
    rest = [(a - base[0], b - base[1], f) for a, b, f in windows[4:]]
    res, i = {}, 0
    for name, count in rows_per_set:
        res[name] = rest[i : i + count]
        i += count
    if i != len(rest):
        raise RuntimeError(f"{len(rest)} counted steps, {i} expected")
    res["_marker"] = base
    return res, stdout


#: Functions of the steady-state gain (the speed filters' Riccati solutions).
RICCATI = re.compile(r"steady_gain|gain_for|dare")


def callgrind_steps(host: Path, only: str, steps: int | None = None) -> int:
    """x86-64 instructions inside wheel_step over a replay of the host twin."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        cmd = [
            "valgrind",
            "--tool=callgrind",
            "--toggle-collect=*wheel_step*",
            f"--callgrind-out-file={out}",
            host,
            only,
        ]
        run(cmd + ([steps] if steps else []))
        m = re.search(r"^(?:summary|totals):\s*(\d+)", out.read_text(errors="replace"), re.M)
        return int(m.group(1)) if m else 0


def x86_figures(host: Path) -> dict:
    """Mean x86-64 instructions per wheel-step: each golden case, and steps
    RECORDING_FROM…RECORDING_STEPS of both wheels of each recording."""
    res = {}
    for c in (0, 1):
        res[f"golden{c}"] = callgrind_steps(host, f"golden{c}") / 400
    for w in ("tethered", "free"):
        c1 = callgrind_steps(host, w, RECORDING_FROM)
        c2 = callgrind_steps(host, w, RECORDING_STEPS)
        res[w] = (c2 - c1) / (2 * (RECORDING_STEPS - RECORDING_FROM))
    return res


def m4_figures(windows: dict) -> dict:
    """Mean and largest instructions and estimated cycles per wheel-step on the M4,
    per golden case and per recording (over RECORDING_FROM…RECORDING_STEPS)."""
    res = {}
    g = windows["golden"]
    sets = {"golden0": g[:400], "golden1": g[400:800]}
    for w in ("tethered", "free"):
        if w in windows:
            sets[w] = windows[w][2 * RECORDING_FROM :]
            sets[w + "_all"] = windows[w]
    for name, ws in sets.items():
        if not ws:
            continue
        ins = [w[0] for w in ws]
        cyc = [w[1] for w in ws]
        res[name] = {
            "mean": sum(ins) / len(ins),
            "max": max(ins),
            "cycles_mean": sum(cyc) / len(cyc),
            "cycles_max": max(cyc),
            "cpi": sum(cyc) / max(1, sum(ins)),
        }
    allw = [
        (w[0], w[1], k, i, w[2])
        for k in ("golden", "tethered", "free")
        for i, w in enumerate(windows.get(k, []))
    ]
    top = max(allw, key=lambda w: (w[0], -w[3]))  # the first of the largest
    res["worst"] = {
        "max": top[0],
        "cycles_max": max(w[1] for w in allw),
        "set": top[2],
        "index": top[3],
        "steps": sum(1 for w in allw if w[0] == top[0]),
        "riccati": sum(v for f, v in top[4].items() if RICCATI.search(f)),
        "functions": sorted(top[4].items(), key=lambda kv: -kv[1]),
    }
    res["riccati_steps"] = {
        k: sum(1 for w in windows.get(k, []) if any(RICCATI.search(f) for f in w[2]))
        for k in ("golden", "tethered", "free")
        if k in windows
    }
    if "tethered" in windows:
        ws = windows["tethered"][2 * RECORDING_FROM :]
        tot: dict[str, int] = {}
        for w in ws:
            for f, v in w[2].items():
                tot[f] = tot.get(f, 0) + v
        res["tethered_functions"] = sorted(
            ((f, v / len(ws)) for f, v in tot.items()), key=lambda kv: -kv[1]
        )
    return res


def worst_step_note(base: dict, golden: list[dict]) -> str:
    """Where the largest step was, and what its inputs had that others had not."""
    w = base["m4"]["worst"]
    if w.get("set") != "golden":
        return ""
    i = w["index"]
    r, prev = golden[i], golden[i - 1] if i > 0 else None
    why = ""
    if prev is not None and prev["case"] == r["case"]:
        dt, dt0 = float(r["dt"]), float(prev["dt"])
        if dt0 > 0 and abs(dt - dt0) > 0.01 * dt0:
            why = (
                f" (dt {dt:.5g} s after {dt0:.5g} s: a new step length, for which every "
                "`dt`-dependent coefficient is computed again and the speed filter, whose "
                "gain cache holds two measurement intervals, computes its steady-state gain)"
            )
    n = w.get("steps", 1)
    if w.get("riccati"):
        why += f"; {w['riccati']} of its instructions solve the Riccati equation"
    return (
        f"The largest step is golden case {r['case']}, step {r['step']}{why}"
        + (f"; {n} steps cost the same" if n > 1 else "")
        + ". "
    )


def bench_variant(key, label, patches, f32, rec: Path, golden: list[dict]) -> dict:
    res = {"key": key, "label": label, "f32": f32}
    work = Path(tempfile.mkdtemp(prefix=f"traction-m4-{key}-"))
    try:
        crate = variant_tree(patches, work) if patches else CRATE
        tdir = TARGET_DIR / "variants" / key
        # f64 on the M4 is soft-float (≈ 10× the instructions): the golden vectors
        # only, to keep the instruction log small; the host twin replays everything.
        m4_rec = rec if f32 else None
        bins = build_m4(crate, tdir, f32=f32, stack=False, recordings=m4_rec)
        fp, em = section_sizes(bins / "m4-footprint"), section_sizes(bins / "m4-empty")
        res["flash"] = flash(fp) - flash(em)
        res["text"] = fp.get(".text", 0) - em.get(".text", 0)
        res["rodata"] = fp.get(".rodata", 0) - em.get(".rodata", 0)
        res["data"] = fp.get(".data", 0) - em.get(".data", 0)
        res["symbols"] = top_symbols(bins / "m4-footprint")
        sets = [("golden", len(golden))]
        if m4_rec is not None:
            sets += [("tethered", 2 * RECORDING_STEPS), ("free", 2 * RECORDING_STEPS)]
        windows, stdout = count_instructions(bins / "m4-golden", sets)
        out = parse_output(stdout)
        res["wheel_bytes"] = out["wheel_bytes"]
        res["digests"] = out["digests"]
        cmp = compare_golden(out, golden, f32=f32)
        res["golden_failed"] = cmp["failed"]
        res["golden_worst"] = max(cmp["worst"].values())
        res["golden_by"] = cmp["worst"]
        res["m4"] = m4_figures(windows)
        res["marker"] = windows["_marker"]
        if shutil.which("valgrind"):
            res["x86"] = x86_figures(build_host(crate, tdir, f32=f32, recordings=rec))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return res


def cmd_bench(args) -> int:
    out_md, page = Path(args.out), Path(args.page)
    try:
        prerequisites()
    except Skip as e:
        print(f"bench m4: skipped: {e}")
        splice(page, [f"Not measured on this machine: {e}.", ""])
        return 0
    rec = TARGET_DIR / "recordings"
    record_inputs(rec)
    golden = golden_rows()
    results = []
    for key, label, patches, f32 in VARIANTS:
        if args.only and key not in args.only:
            continue
        print(f"bench m4: {key} …", flush=True)
        try:
            results.append(bench_variant(key, label, patches, f32, rec, golden))
        except (RuntimeError, subprocess.CalledProcessError) as e:
            results.append({"key": key, "label": label, "f32": f32, "error": str(e)[-500:]})
    if args.only and RESULTS_JSON.exists():
        # Keep the other variants' figures of the last full run.
        old = {r["key"]: r for r in json.loads(RESULTS_JSON.read_text())["results"]}
        old.update({r["key"]: r for r in results})
        results = [old[k] for k, *_ in VARIANTS if k in old]
    version = run(["qemu-system-arm", "--version"]).stdout.splitlines()[0]
    try:
        sens = sensitivity()
    except ImportError as e:
        print(f"bench m4: no sensitivity figures ({e})")
        sens = None
    # Through JSON also when rendered now (tuples become lists, as when re-read).
    data = json.loads(json.dumps({"results": results, "version": version, "sensitivity": sens}))
    RESULTS_JSON.parent.mkdir(parents=True, exist_ok=True)
    RESULTS_JSON.write_text(json.dumps(data, indent=1))
    write_pages(data, out_md, page)
    return 0


#: The last bench's figures (`m4.py render` rewrites the pages from them).
RESULTS_JSON = TARGET_DIR / "bench.json"


def write_pages(data: dict, out_md: Path, page: Path) -> None:
    out_md.write_text(render(data["results"], data["version"], data["sensitivity"]))
    splice(page, summary(data["results"], out_md))
    print(f"bench m4: wrote {out_md} and the section of {page}")


def cmd_render(args) -> int:
    """The pages from the last bench's figures (no measurement)."""
    write_pages(json.loads(RESULTS_JSON.read_text()), Path(args.out), Path(args.page))
    return 0


# ----------------------------------------------------------------------------- page
#: The budget: a 1 kHz loop on a 100 MHz Cortex-M4F.
CLOCK_HZ = 100e6
LOOP_HZ = 1e3
WHEELS = 4
#: Cycles per instruction assumed for the budget: the executed mix at the upper
#: end of the TRM's cycle counts gives ≈ 1.8 at zero wait states; ×1.5 for the
#: flash wait states of a 100 MHz part (hidden for sequential code by its prefetch
#: buffer and cache, exposed on taken branches and literal loads), rounded up.
CPI = 3.0
#: "Room to spare": the pipeline of all wheels takes at most this share of the loop.
SHARE_LIMIT = 0.25


def budget(worst_insns: float) -> tuple[float, float]:
    """(cycles per wheel-step at CPI, share of the 1 kHz loop for WHEELS wheels)."""
    cyc = worst_insns * CPI
    return cyc, WHEELS * cyc / (CLOCK_HZ / LOOP_HZ)


def _get(r: dict, *keys, default=None):
    for k in keys:
        if not isinstance(r, dict) or k not in r:
            return default
        r = r[k]
    return r


def render(results: list[dict], version: str, sens: list | None = None) -> str:
    date = _dt.date.today().isoformat()
    base = next((r for r in results if r["key"] == "f32" and "error" not in r), None)
    per_ms = CLOCK_HZ / LOOP_HZ
    n_golden = len(golden_rows())
    lines = [
        "# Benchmarks on the embedded target: Cortex-M4F",
        "",
        f"Written by `make bench` (`python scripts/m4.py bench`) on {date}, {version}, "
        "`-machine mps2-an386 -cpu cortex-m4`. Instruction counts are exact and repeatable "
        "(QEMU executes the same program the same way whatever the host's load); cycles are "
        "an estimate (below). Harness: `crates/traction-m4` (issue 12 §4); the core is built "
        f"for `{TARGET}` with `--features f32`, release, fat LTO, opt-level 3.",
        "",
        "## What is measured, and how",
        "",
        "* **Flash**: `.text + .rodata + .data` of `m4-footprint` (`Pipeline::new` and "
        "`Pipeline::step` of both golden configurations, chosen at run time so that both are "
        "linked: both speed filters, both trackers, the config validation and the Riccati "
        "solve, libm) minus `m4-empty` (the same runtime without the pipeline), by GNU "
        "`size -A`.",
        "* **RAM per wheel**: `core::mem::size_of::<Pipeline>()` printed on the target (the "
        "whole per-wheel state, its configuration included). The step's deepest stack "
        "(painted before each step, `make test-m4` prints it) is shared by the wheels.",
        "* **Instructions per wheel-step**: QEMU's log of every executed instruction "
        "(`-singlestep -d exec,nochain`), counted between calls of `m4_begin` and `m4_end` "
        "around each `Pipeline::step` (`traction_m4::core_api::wheel_step`, out of line), "
        "minus an empty bracket (the markers' own instructions): the call and the step, "
        "nothing else. Per step, so the largest step is known, not only the mean. Replayed: "
        "the golden vectors (case 0: every default; case 1: modified filter, output feedback, "
        "measured voltage, no traction controller; case 2: Table 2's calibration of the "
        "traction controller; case 3: the defaults with peak seeking; 400 steps each (the "
        "tables show cases 0 and 1; the largest step is over all four), with jittered and bad "
        f"`dt`, missing samples, an encoder jump) and {RECORDING_STEPS} steps × 2 wheels of "
        "the closed loops of the x86 bench (`tethered`, `free`: traction-bench "
        "`record_inputs`), the mean taken over steps "
        f"{RECORDING_FROM}–{RECORDING_STEPS} as the x86 bench's two run lengths do.",
        "* **x86-64**: callgrind on the host twin of the same replay "
        "(`crates/traction-m4/examples/host.rs`, `--toggle-collect=*wheel_step*`), baseline "
        "x86-64, the same steps.",
        "* **Cycles**: QEMU counts instructions, not cycles. Each executed instruction is "
        "given its Cortex-M4 cycle count from the technical reference manual's tables, "
        "taking the upper end of every range: ALU and single-precision FPU operations 1, "
        "loads and stores 2 (back-to-back ones pipeline to 1 on the real core), "
        "LDM/STM/PUSH/POP 1 + N registers, MLA 2, SDIV/UDIV 12, VDIV/VSQRT 14, VMLA/VFMA 3, "
        f"a taken branch 1 + {REFILL} (pipeline refill); memory at zero wait states. This "
        "gives the 'est. cycles' and 'CPI of the mix' columns (≈ 1.8). The budget uses a "
        f"conservative **CPI = {CPI:g}** on the largest step instead: the mix's CPI × 1.5 "
        "for flash wait states (a 100 MHz part runs its flash with 3 or so wait states "
        "behind a prefetch buffer and a small cache, which hide them for sequential code "
        "but not on taken branches and literal loads), rounded up.",
        "",
    ]
    if base:
        wc, share = budget(base["m4"]["worst"]["max"])
        lines += [
            "## The budget",
            "",
            f"A 1 kHz loop on a 100 MHz Cortex-M4F has **{per_ms:,.0f} cycles per ms**. The "
            f"largest wheel-step of every replay above is **{base['m4']['worst']['max']} "
            f"instructions** (est. {base['m4']['worst']['cycles_max']} cycles by the "
            f"instruction mix); at CPI {CPI:g} that is **{wc:,.0f} cycles per wheel**, "
            f"**{WHEELS * wc:,.0f} for a {WHEELS}-wheel robot: {100 * share:.1f} % of the "
            f"loop** ({100 * share / WHEELS:.1f} % per wheel). "
            + worst_step_note(base, golden_rows())
            + "On the closed loops the mean step is "
            + " and ".join(
                f"{base['m4'][k]['mean']:.0f} ({k}: {100 * budget(base['m4'][k]['mean'])[1]:.1f} "
                f"% for {WHEELS} wheels)"
                for k in ("tethered", "free")
                if k in base["m4"]
            )
            + ". Criterion for keeping a "
            f"hand-written kernel or shortcut: without it the {WHEELS} wheels would take more "
            f"than {100 * SHARE_LIMIT:.0f} % of the loop (the rest is the firmware's: drivers, "
            "communication, other estimators, the RTOS).",
            "",
        ]
    lines += [
        "## Results",
        "",
        "Instructions per wheel-step on the M4 (mean / largest), x86-64 instructions of the "
        "same steps (mean), flash of the pipeline and one wheel's state. `Δ` is against the "
        "f32 core as it is.",
        "",
        "| variant | golden 0 M4 | golden 1 M4 | tethered M4 | free M4 | largest step | "
        "x86 golden 0 / 1 / tethered / free | flash (text + rodata) | RAM / wheel | "
        f"{WHEELS} wheels at CPI {CPI:g} |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        if "error" in r:
            lines.append(f"| {r['label']} | {r['error']} | | | | | | | | |")
            continue
        m = r["m4"]

        def cell(name, m=m):
            d = m.get(name)
            return f"{d['mean']:.0f} / {d['max']}" if d else "–"

        x = r.get("x86", {})
        x86 = " / ".join(
            f"{x[k]:.0f}" for k in ("golden0", "golden1", "tethered", "free") if k in x
        )
        worst = m["worst"]["max"]
        _, share = budget(worst)
        delta = ""
        if base and r is not base:
            d = worst - base["m4"]["worst"]["max"]
            delta = f" ({d:+d})"
        flash_cell = f"{r['flash']:,} B ({r['text']:,} + {r['rodata']:,})"
        lines.append(
            f"| {r['label']} | {cell('golden0')} | {cell('golden1')} | {cell('tethered')} | "
            f"{cell('free')} | {worst}{delta} | {x86 or '–'} | {flash_cell} | "
            f"{r['wheel_bytes']} B | {100 * share:.1f} % |"
        )
    lines += [
        "",
        "Estimated cycles per wheel-step from the instruction mix (mean / largest) and the "
        "mix's CPI:",
        "",
        "| variant | golden 0 | golden 1 | tethered | free | CPI of the mix |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        if "error" in r:
            continue
        m = r["m4"]
        cells = []
        for k in ("golden0", "golden1", "tethered", "free"):
            d = m.get(k)
            cells.append(f"{d['cycles_mean']:.0f} / {d['cycles_max']}" if d else "–")
        cpi = max(m[k]["cpi"] for k in ("golden0", "golden1", "tethered", "free") if k in m)
        lines.append(f"| {r['label']} | {' | '.join(cells)} | {cpi:.2f} |")
    lines += [
        "",
        "Outputs: every f32 variant's outputs are compared with the base's (the digest of "
        "all outputs of each replay, on the M4); the golden vectors with the f64 reference "
        f"(f32: ≤ {TOL_F32:.0e} of each output's scale, f64: ≤ {TOL_F64:.0e} relative):",
        "",
        "| variant | golden vs reference | outputs vs the same precision's base |",
        "| --- | --- | --- |",
    ]
    bases = {True: base, False: next((r for r in results if r["key"] == "f64"), None)}
    for r in results:
        if "error" in r:
            continue
        g = (
            f"{n_golden - r['golden_failed']}/{n_golden} steps within, "
            f"largest error {r['golden_worst']:.1e}"
            if not r["golden_failed"]
            else f"**{r['golden_failed']} steps outside**"
        )
        b = bases[r["f32"]]
        if b is None or b is r:
            same = "(base)"
        elif r["digests"] == b["digests"]:
            same = "bit-identical"
        else:
            same = "**differ**"
        lines.append(f"| {r['label']} | {g} | {same} |")
    if base:
        lines += [
            "",
            "The largest symbols of the f32 pipeline's flash (`nm -S`; the blocks are inlined "
            "into `wheel_step`, the configuration code into `main`):",
            "",
            "| symbol | bytes |",
            "| --- | ---: |",
        ]
        lines += [f"| `{s}` | {n:,} |" for s, n in base["symbols"]]
        fns = dict(base["m4"].get("tethered_functions", []))
        worst = base["m4"]["worst"]
        if fns and "functions" in worst:
            top = dict(worst["functions"])
            names = sorted(set(fns) | set(top), key=lambda f: -(top.get(f, 0) + fns.get(f, 0)))
            lines += [
                "",
                "Where the M4's instructions go (f32 as it is), by function: the mean "
                f"tethered step (steps {RECORDING_FROM}–{RECORDING_STEPS}) and the largest "
                "step (the markers and the call left out; the blocks are inlined into "
                "`wheel_step`):",
                "",
                "| function | tethered, mean | largest step |",
                "| --- | ---: | ---: |",
            ]
            for f in names:
                if f.startswith("m4_") or "cortex_m_rt_main" in f:
                    continue  # the markers and the call (subtracted from the totals)
                if fns.get(f, 0) >= 1 or top.get(f, 0) >= 1:
                    lines.append(f"| `{f}` | {fns.get(f, 0):.0f} | {top.get(f, 0)} |")
            if "__aeabi_l2f" in names:
                lines += [
                    "",
                    "`__aeabi_l2f` is the i64 → f32 conversion of the encoder position "
                    "(θ = counts·q, Δθ = Δcounts·q, `encoder.rs`): the M4 has no instruction "
                    "for it, so compiler-builtins does it in software, every step.",
                ]
            rs = base["m4"].get("riccati_steps", {})
            if rs:
                lines += [
                    "",
                    "Steps that compute a steady-state filter gain (a measurement interval "
                    "the gain cache does not hold): "
                    + ", ".join(f"{k} {v}" for k, v in rs.items())
                    + f" (of {n_golden} golden and {2 * RECORDING_STEPS} per recording).",
                ]
    lines += ["", *deletions(results), ""]
    lines += tolerance_section(base, sens)
    return "\n".join(lines) + "\n"


def _worst(results, key):
    r = next((r for r in results if r["key"] == key and "error" not in r), None)
    return (r["m4"]["worst"]["max"], r) if r else (None, None)


#: The core before the deletion of its hand-written kernels and shortcuts (issue 12 §4),
#: measured by `bench` on 2026-12-17 at commit 2da0402 (the one-chain pipeline), f32:
#: M4 instructions per wheel-step (mean, largest) per replay, x86-64 (f32 host twin)
#: means, flash; "with" is the core as it was, "without" the same with the variants
#: smc, dtmemo and finite applied together (outputs bit-identical to "with").
BEFORE = {
    "with": {
        "golden0": (1055, 1954),
        "golden1": (684, 1077),
        "tethered": (895, 926),
        "free": (940, 945),
        "worst": 1954,
        "x86": (1043, 571, 837, 872),
        "flash": 33396,
    },
    "without": {
        "golden0": (1203, 1949),
        "golden1": (835, 1085),
        "tethered": (1171, 1202),
        "free": (1169, 1174),
        "worst": 1949,
        "x86": (1185, 729, 1119, 1091),
        "flash": 33204,
    },
}
#: What was deleted: (what, where, what it bought, what its deletion changed).
DELETED = [
    (
        "table-driven exp (a 2 KB table of 2^(j/256), a degree-4 series)",
        "`math.rs`, f64 only",
        "≈ 25 x86 instructions per exp instead of libm's ≈ 55",
        "not in the f32 build (`libm::expf` all along); f64 outputs move at the ulp level: "
        "the C golden replay's largest relative error 1.43e-13 → 9.54e-14 (tolerance 1e-12)",
    ),
    (
        "Cephes' rational tanh near 0 (inside the boundary layers), one exp beyond",
        "`math.rs`, f64 only",
        "≈ 15 x86 instructions inside the boundary layers",
        "as the exp (`libm::tanhf` all along in f32); with the exp in the figure above",
    ),
    (
        "sliding-mode saturation shortcut and the anti-windup's Lipschitz shortcut "
        "(the tanh skipped when the command is clipped either way)",
        "`control/smc.rs`",
        "one or two tanh per clipped step",
        "outputs bit-identical; the test that proved them exact stays as the law "
        "written out (`the_command_is_the_law_written_out`)",
    ),
    (
        "`DtMemo` (dt-dependent coefficients once per step size, compared as bits)",
        "`math.rs`; the speed filters, accelerometer path, detector, traction controller",
        "an exp per coefficient per step",
        "outputs bit-identical",
    ),
    (
        "`all_finite` (finiteness of several values as one comparison, x − x summed)",
        "`math.rs`; the filters, the reference hold, the vehicle-level blocks",
        "a few comparisons per step",
        "outputs bit-identical",
    ),
    (
        "crate-private `update` twins of the blocks' steps",
        "the pipeline and the blocks",
        "skipping checks the pipeline had made",
        "gone before this measurement: the one-chain pipeline (issue 12 §1–3) calls each "
        "block's public step",
    ),
]
#: x86-64 in f64 (the simulator and the Python extension, which have no such budget),
#: before → after the deletion, callgrind: the pipeline's step (traction-bench
#: `pipeline_steps`, steps 500–2500 × 2 wheels, tethered / free) and one 3 s carpet run
#: of the lean batch (traction-bench `lean_batch`, simulated sensing, per run).
X86_F64 = {"tethered": (845, 1312), "free": (873, 1241), "lean_run": (1340308, 1460162)}


def deletions(results: list[dict]) -> list[str]:
    """The section on the deleted kernels and shortcuts: the measurement that decided
    (BEFORE), what went (DELETED), what it cost on x86 (X86_F64) and the core now."""
    base_w, base = _worst(results, "f32")
    lines = [
        "## What was deleted, and why",
        "",
        "The project's rule: a hand-written kernel or shortcut stays only where a "
        "measurement on the real target shows it is needed. The test: without it, do the "
        f"{WHEELS} wheels still take at most {100 * SHARE_LIMIT:.0f} % of a 1 kHz loop at "
        f"100 MHz (largest step × CPI {CPI:g} × {WHEELS} ≤ "
        f"{SHARE_LIMIT * CLOCK_HZ / LOOP_HZ:,.0f} cycles)? Measured by this harness before "
        "the deletion (2026-12-17, commit 2da0402; the variants applied to a copy of the "
        "core), M4 instructions per wheel-step (mean / largest):",
        "",
        "| f32 core | golden 0 | golden 1 | tethered | free | largest step | x86 golden 0 / 1 "
        f"/ tethered / free | flash | {WHEELS} wheels at CPI {CPI:g} |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    rows = [
        ("with its shortcuts", BEFORE["with"]),
        ("without the SMC shortcuts, `DtMemo` and `all_finite` together", BEFORE["without"]),
    ]
    if base:
        m = base["m4"]
        x = base.get("x86", {})
        rows.append(
            (
                "now (this page: after the deletion, and what came since)",
                {
                    **{
                        k: (round(m[k]["mean"]), m[k]["max"])
                        for k in ("golden0", "golden1", "tethered", "free")
                        if k in m
                    },
                    "worst": base_w,
                    "x86": tuple(round(x[k]) for k in ("golden0", "golden1", "tethered", "free"))
                    if x
                    else (),
                    "flash": base["flash"],
                },
            )
        )
    for label, b in rows:
        cells = [
            f"{b[k][0]} / {b[k][1]}" if k in b else "–"
            for k in ("golden0", "golden1", "tethered", "free")
        ]
        x86 = " / ".join(str(v) for v in b["x86"]) or "–"
        lines.append(
            f"| {label} | {' | '.join(cells)} | {b['worst']} | {x86} | {b['flash']:,} B | "
            f"{100 * budget(b['worst'])[1]:.1f} % |"
        )
    w0, w1 = BEFORE["with"], BEFORE["without"]
    lines += [
        "",
        "The budget is set by the largest step, a step with a new `dt` (every coefficient "
        "computed, the speed filter's Riccati solve), where no shortcut applies: without "
        f"them it moved by {w1['worst'] - w0['worst']:+d} instructions, "
        f"{100 * budget(w1['worst'])[1]:.1f} % of the loop, within the limit. The means "
        f"rose by {w1['tethered'][0] - w0['tethered'][0]:+d} (tethered) and "
        f"{w1['free'][0] - w0['free'][0]:+d} (free), to "
        f"{100 * budget(w1['tethered'][0])[1]:.0f} % of the loop on average. So every one "
        "was deleted (one commit each, with the Rust tests in f64 and f32, `make test-m4`, "
        "the C golden replay and the golden checks passing at their stated tolerances; no "
        "tolerance changed, no golden file regenerated):",
        "",
        "| deleted | where | what it bought | what its deletion changed |",
        "| --- | --- | --- | --- |",
    ]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in DELETED]
    t, f, lr = X86_F64["tethered"], X86_F64["free"], X86_F64["lean_run"]
    lines += [
        "",
        "What it cost where there is no such budget, x86-64 in f64 (the simulator, the "
        "Python extension, a PC running the C ABI), callgrind, before → after: the "
        f"pipeline's step (traction-bench `pipeline_steps`) {t[0]} → {t[1]} instructions "
        f"tethered ({100 * (t[1] / t[0] - 1):+.0f} %), {f[0]} → {f[1]} free "
        f"({100 * (f[1] / f[0] - 1):+.0f} %): libm's exp and tanh, and an exp per "
        "coefficient per step; a 3 s closed-loop run of the lean batch (carpet, the plant "
        f"at 1 kHz dominating) {lr[0] / 1e6:.2f} M → {lr[1] / 1e6:.2f} M instructions "
        f"({100 * (lr[1] / lr[0] - 1):+.0f} %). The x86 bench's goal of ≤ 600 instructions "
        "per step (docs/benchmarks.md, section 1) was already missed by the one-chain "
        "pipeline before the deletion (845).",
        "",
        "Not deleted: the speed filter's two-interval gain cache (the steady-state gain for "
        "an interval it holds, instead of a Riccati solve: 644 M4 instructions) is not a "
        "hand-tuned kernel of arithmetic, and its removal was not measured.",
        "",
        "Since the deletion: the detector's derived thresholds (grip statistics, three "
        "low-passes), issue 14's traction controller (its engagement slip, the release "
        "low-pass, peak seeking in golden case 3) and the split of the step into measure "
        "and complete (for the vehicle) added the difference between the last two rows of "
        "the first table. The largest step is again a step with a new `dt`; restoring the "
        "deleted kernels would not shorten it (`DtMemo` skips only a repeated `dt`, the "
        "shortcuts are exact skips on saturated steps). What would: quantising `dt` for "
        "the coefficients and the gain cache (a fixed-rate loop computes them once), "
        "libm's software `sqrtf`/`fmaxf` replaced by the FPU's VSQRT and a compare "
        "(a hand kernel the rule would have to justify). Open: the criterion is not met on "
        "that step today. One cache came back after this measurement, for x86's sake: "
        "the detector's three low-pass gains, computed again only when `dt` changes "
        "(they were 8 % of a lean batch run's instructions, 75.4 M → 69.4 M for 64 runs "
        "of carpet; issue 12 requires the lean batch to stay ≥ 5× the NumPy one).",
    ]
    return lines


#: Model errors the golden comparison must catch (field → changed value), for
#: `sensitivity`: the reference replays the same inputs with one of them changed.
PERTURBATIONS = [
    ("motor inertia +1 %", {"inertia": 1.01e-3}),
    ("motor damping +1 %", {"damping": (0.002 + 0.117 * 0.33) * 1.01}),
    ("wheel radius +0.1 %", {"wheel_radius": 0.05005}),
    ("4097 instead of 4096 counts/rev", {"counts_per_rev": 4097.0}),
]


def sensitivity() -> list[tuple[str, list[float]]]:
    """How far a small model error moves the outputs: the NumPy reference replays the
    golden inputs with one parameter changed; the largest error of a real output
    relative to its scale, per case (the measure of the f32 comparison). Needs
    numpy and scipy (the reference's imports)."""
    sys.path.insert(0, str(GOLDEN_CSV.parent))
    import pipeline_reference as ref  # noqa: PLC0415 (numpy/scipy only here)

    rows = golden_rows()
    res = []
    for label, change in PERTURBATIONS:
        per_case = []
        for case in (0, 1):
            p = ref.Pipeline(ref.Config(**{**ref.CASES[case], **change}))
            rs = [r for r in rows if int(r["case"]) == case]
            worst = 0.0
            outs = []
            for r in rs:
                x = ref.Input(
                    position_kind=int(r["position_kind"]),
                    counts=int(r["counts"]),
                    **{
                        k: float(r[k])
                        for k in (
                            "angle",
                            "accel",
                            "pitch",
                            "applied_voltage",
                            "theta_ref",
                            "omega_ref",
                            "accel_ref",
                        )
                    },
                )
                outs.append(p.step(x, float(r["dt"])))
            for i, name in enumerate(OUTPUTS):
                if i in INTEGER_OUTPUTS:
                    continue
                want = [float(r[name]) for r in rs]
                s = max((abs(w) for w in want if math.isfinite(w)), default=0.0)
                for o, w in zip(outs, want, strict=True):
                    g = float(o[name])
                    if s > 0 and math.isfinite(w) and math.isfinite(g):
                        worst = max(worst, abs(g - w) / s)
            per_case.append(worst)
        res.append((label, per_case))
    return res


def tolerance_section(base: dict | None, sens: list | None) -> list[str]:
    eps = 2.0**-23
    lines = [
        "## Tolerance of the f32 golden replay (`make test-m4`)",
        "",
        f"|got − want| ≤ {TOL_F32:.0e} × S for every real output, S the largest |value| of "
        "that output over the case (the f64 reference's); NaN exactly where the reference has "
        "NaN; detector state, state change and flags exactly; and the M4's outputs "
        "bit-identical to the host's f32 build (`examples/host.rs`). Why this, and why "
        f"{TOL_F32:.0e}:",
        "",
        "* Relative to the output's scale, not to each value: f32 rounds every operation to "
        f"within ½ε of its result (ε = 2⁻²³ ≈ {eps:.2g}), so the error of an output is a "
        "multiple of ε times the magnitudes that flowed into it, not of the output itself "
        "(α̂ = ω̂ − v̂/r near zero has no relative accuracy in any precision).",
        "* A priori: the inputs are rounded to f32 once (½ε each), each output is a few "
        "tens of roundings away from its inputs and state. The estimators and low-passes "
        "contract (their rounding errors decay; gain 1/(1 − pole) ≤ 11 for the slowest, the "
        "0.1 s low-pass on ν at 100 Hz); the integrators (v̂, e0; θ is an integer count "
        "times q) accumulate theirs over the 400 steps, as a random walk ≈ √400 = 20 "
        "roundings; the largest cancellation in the chain is ω̇̂ = −(B/J)ω̂ + (K/J)u + d̂, "
        "whose terms are ≈ 15× the scale of α̇̂ on case 1. Together: some 10…300 ε, "
        "1e-6…4e-5 of the scale. A strict worst case (every rounding aligned, 400 steps "
        "of linear growth) would be ≈ 1e-3: no use as a test.",
    ]
    if base and "golden_by" in base:
        by = base["golden_by"]
        top = sorted(by.items(), key=lambda kv: -kv[1])
        w_name, w = top[0]
        lines.append(
            f"* Measured (the M4, bit-identical to the host's f32 build): largest **{w:.2g}** "
            f"of the scale ({w_name}), {w / eps:.0f} ε; "
            + ", ".join(f"{k} {v:.1g}" for k, v in top[1:])
            + f". {TOL_F32:.0e} is {TOL_F32 / w:.0f}× the measurement and above the "
            "a priori range."
        )
    if sens:
        lo = min(min(c) for _, c in sens)
        lines.append(
            "* Not loose: a real error is far above it. The reference replaying the same "
            "inputs with one parameter changed moves the largest output by (case 0 / case 1, "
            "of the scale): "
            + "; ".join(f"{label} {c[0]:.1g} / {c[1]:.1g}" for label, c in sens)
            + f": at least {lo / TOL_F32:.0f}× the tolerance (`python scripts/m4.py "
            "sensitivity`)."
        )
    lines.append(
        "* Integers exactly, no exception: no threshold crossing of the detector, no "
        "saturation and no flag differs between f32 and the f64 reference on these vectors. "
        "If a change of the core makes one cross a step earlier or later in f32, the test "
        "fails and names the step; the fix is then to move the golden scenario's crossing "
        "away from its threshold, not to widen the comparison."
    )
    return lines


def summary(results: list[dict], md: Path) -> list[str]:
    base = next((r for r in results if r["key"] == "f32" and "error" not in r), None)
    if base is None:
        err = next((r.get("error") for r in results if r["key"] == "f32"), "not run")
        return [f"Not measured: {err}", ""]
    m, x = base["m4"], base.get("x86", {})
    wc, share = budget(m["worst"]["max"])
    x64 = next((r.get("x86", {}) for r in results if r["key"] == "f64"), {})
    keys = ("golden0", "golden1", "tethered", "free")
    x86 = ""
    if x:
        x86 = " (x86-64, same steps, f32 build: " + " / ".join(f"{x[k]:.0f}" for k in keys)
        if x64:
            x86 += "; f64 build: " + " / ".join(f"{x64[k]:.0f}" for k in keys)
        x86 += ")"
    return [
        f"The core built for the Cortex-M4F (`{TARGET}`, f32) and run on QEMU's "
        f"mps2-an386: mean instructions per wheel-step golden case 0 / case 1 / tethered / "
        f"free **{m['golden0']['mean']:.0f} / {m['golden1']['mean']:.0f} / "
        f"{m['tethered']['mean']:.0f} / {m['free']['mean']:.0f}**{x86}, largest step "
        f"**{m['worst']['max']}**; flash **{base['flash']:,} bytes**, RAM **{base['wheel_bytes']} "
        f"bytes per wheel**. A 1 kHz loop of {WHEELS} wheels on a 100 MHz M4F at CPI {CPI:g}: "
        f"**{100 * share:.1f} %** of the loop"
        + (
            ", within the 25 % criterion. "
            if share <= 0.25
            else (
                f", **over** the 25 % criterion on that step (a new `dt`: the speed filter's "
                f"Riccati solve and every coefficient's exp; the closed loops' mean steps take "
                f"{100 * budget(m['tethered']['mean'])[1]:.1f} / "
                f"{100 * budget(m['free']['mean'])[1]:.1f} %). "
            )
        )
        + "The core's hand-written kernels and "
        "shortcuts (the table exp, the Cephes tanh, the sliding-mode shortcuts, `DtMemo`, "
        "`all_finite`) were deleted when the measurement showed the M4 within the budget "
        "without them (23.4 % then); what went, why, what it cost on x86, and what has "
        f"grown since: [{md.name}]({md.name}).",
        "",
    ]


SECTION = "## Embedded target: Cortex-M4F"


def splice(page: Path, body: list[str]) -> None:
    """Put (or replace) the M4 section at the end of `page`."""
    text = page.read_text() if page.exists() else ""
    i = text.find(SECTION)
    if i >= 0:
        j = text.find("\n## ", i + len(SECTION))
        tail = text[j + 1 :] if j >= 0 else ""
        text = text[:i].rstrip("\n") + "\n\n" + ("\n" + tail if tail else "")
    text = text.rstrip("\n") + "\n\n" + "\n".join([SECTION, "", *body])
    page.write_text(text.rstrip("\n") + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="m4.py", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("test", help="the golden vectors on the emulated M4 (make test-m4)")
    sub.add_parser("sensitivity", help="how far small model errors move the golden outputs")
    b = sub.add_parser("bench", help="flash, RAM, instructions per wheel-step (make bench)")
    b.add_argument("--out", default=str(ROOT / "docs" / "benchmarks_m4.md"))
    b.add_argument("--page", default=str(ROOT / "docs" / "benchmarks.md"))
    b.add_argument("--only", nargs="*", help="variant keys to run (default: all)")
    r = sub.add_parser("render", help="rewrite the pages from the last bench's figures")
    r.add_argument("--out", default=str(ROOT / "docs" / "benchmarks_m4.md"))
    r.add_argument("--page", default=str(ROOT / "docs" / "benchmarks.md"))
    args = p.parse_args(argv)
    try:
        if args.cmd == "render":
            return cmd_render(args)
        if args.cmd == "sensitivity":
            for label, c in sensitivity():
                print(f"{label}: case 0 {c[0]:.3g}, case 1 {c[1]:.3g} of the scale")
            return 0
        return cmd_test(args) if args.cmd == "test" else cmd_bench(args)
    except (RuntimeError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as e:
        detail = getattr(e, "stderr", "") or ""
        print(f"m4.py {args.cmd}: {e}\n{detail}"[-4000:], file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
