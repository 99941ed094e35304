"""Tether potentiometer calibration (thesis 3.6.3): scale, parabola, [tether] snippet."""

from __future__ import annotations

import json

import numpy as np
import pytest

import traction
from traction import cli
from traction.fit import fit_tether, fit_tether_table

C_TRUE = (5.0, 108.0, -139.0)  # the simulator's default tether (N, N/m, N/m^2)
K_TRUE = 0.035  # m/V


def _table(rng, n=20, noise_v=0.01, noise_f=0.1):
    x = np.linspace(0.0, 0.3, n)
    v = x / K_TRUE + rng.normal(0, noise_v, n)
    f = C_TRUE[0] + C_TRUE[1] * x + C_TRUE[2] * x**2 + rng.normal(0, noise_f, n)
    return v, x, f


def test_recovers_the_generating_calibration():
    v, x, f = _table(np.random.default_rng(0))
    t = fit_tether(v, x, f)
    assert t.meters_per_volt == pytest.approx(K_TRUE, rel=0.01)
    for got, want, se in zip(t.coefficients, C_TRUE, t.coefficients_stderr, strict=True):
        assert got == pytest.approx(want, rel=0.05)
        assert abs(got - want) < 4 * se
    # force vs volts is the same parabola in volts
    a = t.coefficients_volts
    assert a[1] == pytest.approx(C_TRUE[1] * K_TRUE, rel=0.05)
    assert a[2] == pytest.approx(C_TRUE[2] * K_TRUE**2, rel=0.1)
    assert abs(t.offset) < 3 * t.offset_stderr + 1e-3
    assert t.notes == []


def test_snippet_is_a_valid_scenario_tether_table(tmp_path):
    v, x, f = _table(np.random.default_rng(1))
    t = fit_tether(v, x, f)
    sc = traction.load_scenario("carpet").with_overrides(t.tether_toml())
    th = sc.resolved["tether"]
    assert th["coefficients"] == pytest.approx(list(t.coefficients))
    assert th["meters_per_volt"] == pytest.approx(t.meters_per_volt)
    # the simulator's tether volts are x / meters_per_volt with the fitted scale
    run = traction.simulate(sc, 0)
    np.testing.assert_allclose(run["tether.volts"], run["truth.x"] / t.meters_per_volt)


def test_units_partial_rows_and_cli(tmp_path, capsys):
    rng = np.random.default_rng(2)
    v, x, f = _table(rng)
    rows = [f"{a},{b * 1e3},{c / 9.80665}" for a, b, c in zip(v, x, f, strict=True)]
    rows[3] = f"{v[3]},,"  # volts only: used by nothing but counted out
    rows.append("1.0,35.0,")  # a scale-only row
    p = tmp_path / "cal.csv"
    p.write_text("volts,displacement,load\n" + "\n".join(rows) + "\n")
    t = fit_tether_table(p, load_unit="kg", displacement_unit="mm")
    assert t.n_scale == 20 and t.n_force == 19 and t.n_force_volts == 19
    assert t.coefficients[1] == pytest.approx(C_TRUE[1], rel=0.05)
    out = tmp_path / "o"
    rc = cli.main(
        [
            "fit",
            "tether",
            str(p),
            "--load-unit",
            "kg",
            "--displacement-unit",
            "mm",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    said = capsys.readouterr().out
    assert "[tether]" in said and "coefficients = [" in said and "meters_per_volt = " in said
    assert json.loads((out / "tether.json").read_text())["n_scale"] == 20
    assert (out / "tether.png").stat().st_size > 10_000
    assert (out / "tether.toml").read_text().count("[tether]") == 1


def test_errors(tmp_path, capsys):
    with pytest.raises(ValueError, match="not positive"):
        fit_tether(np.array([1.0, 2, 3, 4]), np.array([-0.01, -0.02, -0.03, -0.04]), np.ones(4))
    with pytest.raises(ValueError, match="at least 4 rows with a load"):
        fit_tether(np.array([1.0, 2, 3]), np.array([0.01, 0.02, 0.03]), np.ones(3))
    p = tmp_path / "c.csv"
    p.write_text("V,x,F\n1,2,3\n")
    assert cli.main(["fit", "tether", str(p)]) == 2
    err = capsys.readouterr().err
    assert "no column 'volts'" in err and "columns: V, x, F" in err and "Traceback" not in err
