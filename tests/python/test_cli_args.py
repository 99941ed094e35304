"""No command ends in a traceback for a bad argument (issue 11.3).

Every subcommand is taken from the parser itself, and every argument of each is driven
with the bad values of its kind (traction._args): negative, zero, huge, NaN, a missing
path, a directory where a file is expected, an empty file, /dev/null, a file of random
bytes, an output directory inside a file. Each must end with exit status 2, one line on
stderr naming the argument (or the offending file), no traceback, and nothing written.
A subcommand or an argument this test does not know how to drive fails it: give the
argument a traction._args type (or choices) and the subcommand a line in VALID."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import make_run

from traction import cli

ROOT = Path(__file__).resolve().parents[2]

#: A command line that parses, per subcommand ({...}: files made by the fixture).
VALID = {
    "demo": ["demo"],
    "sim": ["sim", "carpet"],
    "table2": ["table2"],
    "compare": ["compare"],
    "tune": ["tune", "robot2/pull"],
    "faults": ["faults"],
    "analyze": ["analyze", "{log}", "--robot", "{robot}"],
    "sweep": ["sweep", "table2", "--seeds", "1"],
    "fit": ["fit", "slip", "{slip}"],
}

#: Bad values per kind of argument; "@name" is a path made by the fixture.
NUMBERS = {
    "seed": ["", "-1", "18446744073709551616", "99999999999999999999", "nan", "1.5", "seven"],
    "count": ["", "0", "-1", "1001", "99999999999999999999", "nan", "2.5"],
    "sweep_count": ["0", "-1", "1000001", "99999999999999999999", "nan", "2.5"],
    "positive": ["0", "-1", "nan", "inf", "1e400", "1e7"],
    "name": ["", "  ", "a\tb"],
    "choice": ["bogus"],
}
FILES = ["@missing", "@directory", "@empty", "/dev/null", "@random"]
BAD = {
    **NUMBERS,
    "input_file": FILES,
    "text_file": FILES,
    "scenario": [*FILES, "no_such_shipped_scenario"],
    "log_path": ["@missing", "@empty", "/dev/null", "@random", "@directory"],
    # analyze's inputs: a log as above, a directory of runs (none in it), a glob that
    # matches nothing
    "log_or_runs": ["@missing", "@empty", "/dev/null", "@random", "@directory", "@nomatch"],
    "output_dir": ["@random", "@random/sub", ""],
    "address": ["", "auto:1", "host", "host:0", "host:65536", "host:x", "ray://", "a b:1"],
    "grid_axis": ["", "x", "=1:2:3", "a.b=", "a.b=1:2:0", "a.b=1:nan:3", "a.b=1:2:3:4", "a..b=1"],
    "random_axis": ["", "a.b", "a.b=1", "a.b=2:1", "a.b=0:1:log", "a.b=1:inf", "a.b=1:2:lin"],
    "seed_list": ["0", "-1", "3:3", "5:2", "1,,2", "1,-2", "x", "1.5", "1000001"],
    "metric_list": ["", "bogus", "alpha_ss,", "alpha_ss,bogus"],
}


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    p = cli.build_parser()
    (sp,) = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sp.choices)


def _kind(action: argparse.Action) -> str | None:
    if action.nargs == 0:  # a flag (--quiet, --no-plots, --help): no value to get wrong
        return "flag"
    if action.choices is not None:
        return "choice"
    return getattr(action.type, "kind", None)


def _cases():
    for cmd, parser in _subcommands().items():
        for action in parser._actions:
            kind = _kind(action)
            if kind == "flag":
                continue
            label = action.option_strings[0] if action.option_strings else action.dest
            for value in BAD.get(kind or "", [None]):
                yield pytest.param(cmd, label, kind, value, id=f"{cmd}-{label}-{value!r}")


@pytest.fixture
def files(tmp_path, sim_robot):
    from traction.logs import write_sim_log_csv

    d = tmp_path / "in"
    d.mkdir()
    log = write_sim_log_csv(d / "log.csv", make_run(), sim_robot)
    (d / "empty").write_bytes(b"")
    (d / "directory").mkdir()
    (d / "random").write_bytes(np.random.default_rng(0).bytes(4096))
    return {
        "{log}": str(log),
        "{robot}": str(log.with_name("log.robot.toml")),
        "{slip}": str(ROOT / "examples" / "fit" / "slip_force.csv"),
        "@missing": str(d / "missing.csv"),
        "@directory": str(d / "directory"),
        "@empty": str(d / "empty"),
        "@random": str(d / "random"),
        "@random/sub": str(d / "random" / "sub"),
        "@nomatch": str(d / "no_such_*.csv"),
    }


def test_every_subcommand_has_a_valid_command_line():
    assert set(_subcommands()) == set(VALID), "add the new subcommand to VALID"


@pytest.mark.parametrize(("cmd", "label", "kind", "value"), list(_cases()))
def test_a_bad_argument_is_one_line_exit_2_and_nothing_written(
    cmd, label, kind, value, files, tmp_path, monkeypatch, capsys
):
    assert kind in BAD, (
        f"`traction {cmd}` argument {label} is not validated where it is parsed: give it "
        "a traction._args type (or choices) and add its bad values here"
    )
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    argv = [files.get(a, a) for a in VALID[cmd]]
    bad = files.get(value, value)
    parser = _subcommands()[cmd]
    action = next(a for a in parser._actions if label in (a.dest, *a.option_strings))
    if action.option_strings:
        argv = [*argv, label, bad]
        if label != "--out":
            argv += ["--out", str(work / "out")]
    else:
        positionals = [a for a in parser._actions if not a.option_strings]
        argv[1 + positionals.index(action)] = bad
        argv += ["--out", str(work / "out")]
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 2, (argv, err)
    assert "Traceback" not in err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"traction {cmd}: error: "), lines[0]
    assert f"argument {label}" in lines[0] or (bad and bad in lines[0]), lines[0]
    assert not list(work.iterdir()), f"{argv} wrote {list(work.iterdir())}"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["sim", "carpet", "--seed", "-1"], "argument --seed"),
        (["sim", "carpet", "--seed", "99999999999999999999"], "argument --seed"),
        (["demo", "--seeds", "0"], "argument --seeds"),
        (["fit", "slip", "/dev/null"], "argument data: /dev/null: not a regular file"),
    ],
)
def test_the_commands_of_issue_11_through_the_entry_point(argv, needle, tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "traction", *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr, r.stderr
    assert not list(tmp_path.iterdir())
