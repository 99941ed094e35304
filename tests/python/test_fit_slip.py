"""Magic Formula fit: recovers the generating coefficients (simulated and synthetic data)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import traction
from traction import cli
from traction.fit import (
    fit_magic_formula,
    fit_slip_table,
    magic_formula_jacobian,
    magic_formula_mu,
)


def test_numpy_formula_matches_native_and_jacobian_matches_differences():
    k = np.linspace(-1.5, 1.5, 301)
    for p in [(6.0, 1.3, 0.58, 0.0), (12.0, 1.7, 0.9, -2.0), (3.0, 1.1, 0.3, 0.8)]:
        np.testing.assert_allclose(
            magic_formula_mu(k, *p), traction.magic_formula(k, *p), atol=1e-12
        )
        j = magic_formula_jacobian(k, *p)
        for i in range(4):
            h = 1e-6 * max(1.0, abs(p[i]))
            up, dn = list(p), list(p)
            up[i] += h
            dn[i] -= h
            fd = (magic_formula_mu(k, *up) - magic_formula_mu(k, *dn)) / (2 * h)
            np.testing.assert_allclose(j[:, i], fd, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(
    "true",
    [(6.0, 1.3, 0.58, -0.5), (10.0, 1.65, 0.9, 0.4), (4.0, 1.4, 0.22, -1.5)],
)
def test_synthetic_noisy_data_within_5_percent(true):
    rng = np.random.default_rng(7)
    k = rng.uniform(-0.05, 1.2, 400)
    mu = traction.magic_formula(k, *true) + rng.normal(0, 0.005, k.size)
    f = fit_magic_formula(k, mu)
    for name, v in zip("bcde", true, strict=True):
        got = getattr(f, name)
        assert got == pytest.approx(v, rel=0.05), (name, got, v)
        # the true value within 4 standard errors
        assert abs(got - v) < 4 * f.stderr[name] + 1e-12, (name, got, v, f.stderr[name])
    assert f.rms == pytest.approx(0.005, rel=0.2)


def test_standard_errors_match_the_scatter_of_repeated_fits():
    true = (8.0, 1.5, 0.7, -0.3)
    fits = []
    for seed in range(25):
        rng = np.random.default_rng(100 + seed)
        k = rng.uniform(0.0, 1.0, 200)
        fits.append(
            fit_magic_formula(k, traction.magic_formula(k, *true) + rng.normal(0, 0.01, 200))
        )
    for i, name in enumerate("bcde"):
        scatter = np.std([getattr(f, name) for f in fits], ddof=1)
        se = np.median([f.stderr[name] for f in fits])
        assert 0.5 < scatter / se < 2.0, (name, scatter, se)
        assert abs(np.mean([getattr(f, name) for f in fits]) - true[i]) < 3 * se


@pytest.mark.parametrize("wheel, d_rel", [("right", 0.0), ("left", -0.03)])
def test_simulated_run_recovers_the_surface(wheel, d_rel):
    sc = traction.load_scenario("carpet")
    run = traction.simulate(sc, 0)
    f = fit_magic_formula(run[f"truth.{wheel}.contact_slip"], run[f"truth.{wheel}.mu"])
    # carpet preset B, C, D, E = 6, 1.3, 0.58, 0; the left wheel has mismatch.peak_friction
    d = 0.58 * (1 + sc.resolved["mismatch"]["peak_friction"]) if d_rel else 0.58
    assert f.b == pytest.approx(6.0, rel=0.05)
    assert f.c == pytest.approx(1.3, rel=0.05)
    assert f.d == pytest.approx(d, rel=0.05)
    assert abs(f.e) < 0.05  # E = 0: an absolute tolerance


def test_simulated_run_with_noise_and_nonzero_e(tmp_path):
    sc = traction.load_scenario("carpet").with_overrides(
        "[surface]\nb = 9.0\nc = 1.5\nd = 0.75\ne = -0.8\n"
    )
    run = traction.simulate(sc, 0)
    rng = np.random.default_rng(0)
    k = run["truth.right.contact_slip"]
    mu = run["truth.right.mu"] + rng.normal(0, 0.003, k.size)
    f = fit_magic_formula(k, mu)
    for name, v in zip("bcde", (9.0, 1.5, 0.75, -0.8), strict=True):
        assert getattr(f, name) == pytest.approx(v, rel=0.05), name


def test_cli_fit_slip_from_sim_csv_and_force_table(tmp_path, capsys):
    sim = tmp_path / "sim"
    assert cli.main(["sim", "carpet", "--out", str(sim)]) == 0
    capsys.readouterr()
    out = tmp_path / "fit"
    assert cli.main(["fit", "slip", str(sim / "carpet_seed0.csv"), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "truth.right.contact_slip" in said and "std. error" in said
    res = json.loads((out / "magic_formula.json").read_text())
    assert res["coefficients"]["b"] == pytest.approx(6.0, rel=0.05)
    assert (out / "magic_formula.png").stat().st_size > 10_000
    snippet = (out / "magic_formula.toml").read_text()
    sc = traction.load_scenario("carpet").with_overrides(snippet)
    assert sc.resolved["surface"]["b"] == pytest.approx(res["coefficients"]["b"])
    # a user table of slip and force [N]
    rng = np.random.default_rng(3)
    k = np.linspace(0, 1, 80)
    force = 14.9 * traction.magic_formula(k, 7.0, 1.6, 0.8, 0.2) + rng.normal(0, 0.02, 80)
    tab = tmp_path / "tyre.csv"
    tab.write_text("slip,Fx\n" + "".join(f"{a},{b}\n" for a, b in zip(k, force, strict=True)))
    rc = cli.main(
        [
            "fit",
            "slip",
            str(tab),
            "--force-column",
            "Fx",
            "--normal-load",
            "14.9",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    capsys.readouterr()
    f = fit_slip_table(tab, force_column="Fx", normal_load=14.9)
    assert f.d == pytest.approx(0.8, rel=0.05) and f.b == pytest.approx(7.0, rel=0.05)
    # errors: one line, exit 2
    assert cli.main(["fit", "slip", str(tab), "--force-column", "Fx"]) == 2
    assert "--normal-load" in capsys.readouterr().err
    assert cli.main(["fit", "slip", str(tab)]) == 2
    err = capsys.readouterr().err
    assert "no column 'mu'" in err and "columns: slip, Fx" in err
    (tmp_path / "bad.csv").write_text("slip,mu\n0.1,abc\n")
    assert cli.main(["fit", "slip", str(tmp_path / "bad.csv")]) == 2
    assert "line 2" in capsys.readouterr().err
