"""Controller configuration in scenarios (issue 3): the sliding-mode tracker in the
closed loop, validation messages that name the field, and the slip-ratio baseline
vs the slip-velocity controller."""

from __future__ import annotations

import numpy as np
import pytest

from traction import _native
from traction._api import shipped_scenario_text
from traction.thesis import control as ce

FREE_SMC = """
[tether]
enabled = false
[controller]
tracker = "sliding_mode"
traction = "none"
[controller.sliding_mode]
disturbance_bound = 0.15
[controller.model_error]
inertia = {dj}
damping = {db}
"""


@pytest.mark.parametrize(
    ("dj", "db"), [(0.0, 0.0), (0.2, 0.2), (0.2, -0.2), (-0.2, 0.2), (-0.2, -0.2)]
)
def test_sliding_mode_tracks_the_reference(dj, db):
    """carpet_free with the SMC tracker (K = [400, 40], ε = 0.1, β = 1.2ρ), nominal
    and with ±20 % inertia/damping model error: true ω vs θ̇_r within 0.8 rad/s on the
    ramp (from 0.3 s after its start: the gearbox breakaway), 0.15 rad/s on the
    5 rad/s plateau (from 0.5 s after it is reached), 0.05 rad/s on average there."""
    r = _native.simulate(FREE_SMC.format(dj=dj, db=db), 2)
    t, ref = r["time"], r["ref.omega"]
    ramp = (t > 1.3) & (t < 1.0 + 5.0 / 3.0)
    plateau = t > 1.0 + 5.0 / 3.0 + 0.5
    for w in ("right", "left"):
        e = np.abs(r[f"truth.{w}.omega"] - ref)
        assert e[ramp].max() < 0.8, (w, e[ramp].max())
        assert e[plateau].max() < 0.15, (w, e[plateau].max())
        assert e[plateau].mean() < 0.05, (w, e[plateau].mean())
        assert np.all(np.isfinite(r[f"ctrl.{w}.s"]))


@pytest.mark.parametrize(
    ("fragment", "field"),
    [
        ("[controller.slip_velocity]\neta = -1.0", "controller.slip_velocity.eta"),
        ("[controller.slip_velocity]\nepsilon = -1.0", "controller.slip_velocity.epsilon"),
        (
            "[controller.slip_velocity]\nslip_inertia = 1e9",
            "controller.slip_velocity.slip_inertia",
        ),
        ("[controller.slip_velocity]\nsmoothing = -0.1", "controller.slip_velocity.smoothing"),
        ("[controller.slip_ratio]\nlambda_target = 1.5", "controller.slip_ratio.lambda_target"),
        ("[controller.sliding_mode]\nk1 = 0.0", "controller.sliding_mode.k1"),
        ("[controller.sliding_mode]\nbeta_factor = 101.0", "controller.sliding_mode.beta_factor"),
        ("[controller.left.sliding_mode]\nk0 = -1.0", "controller.left.sliding_mode.k0"),
        ("[controller.right.output_feedback]\nki = -4.0", "controller.right.output_feedback.ki"),
    ],
)
def test_validation_names_the_field_and_range(fragment, field):
    with pytest.raises(ValueError) as exc:
        _native.validate_scenario(fragment)
    msg = str(exc.value)
    assert msg.startswith(field + ":"), msg
    assert "allowed" in msg


def test_negative_decay_rate_is_explained():
    with pytest.raises(
        ValueError, match=r"controller\.slip_velocity\.decay_rate.*decay_rate = 0\.2"
    ):
        _native.validate_scenario("[controller.slip_velocity]\ndecay_rate = -0.2")


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match=r"^controller\.traction: line 2: unknown variant `abs`"):
        _native.validate_scenario('[controller]\ntraction = "abs"')


def test_shipped_scenarios_keep_their_controller():
    """carpet/sand keep the output-feedback tracker alone (no traction correction)."""
    for name in ("carpet", "sand", "carpet_free"):
        r = _native.simulate(shipped_scenario_text(name), 0)
        assert np.all(r["ctrl.right.nu"] == 0.0)
        assert np.all(np.isnan(r["ctrl.right.s"]))
    for name in ("table2", "table2_printed"):
        _native.validate_scenario(shipped_scenario_text(name))


def test_toml_round_trip():
    doc = ce.load_toml("table2")
    text = ce.with_traction(doc, kind="slip_ratio", eta=1.2)
    import json

    resolved = json.loads(_native.validate_scenario(text))
    assert resolved["controller"]["traction"] == "slip_ratio"
    assert resolved["controller"]["slip_ratio"]["eta"] == 1.2
    assert resolved["surface"]["d"] == doc["surface"]["d"]
    assert resolved["controller"]["left"]["sliding_mode"]["k0"] == 1600.0


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    return ce.run_comparison(2, out, progress=False), out


def test_comparison_files(comparison):
    summary, out = comparison
    for name in ("comparison.csv", "comparison.txt", "comparison.png", "comparison_low_speed.png"):
        assert (out / name).stat().st_size > 0
    assert set(summary["controllers"]) == {label for label, _ in ce.COMPARISON}


def test_slip_ratio_baseline_chatters_at_stall(comparison):
    """At the stall v̂ ≈ 0, so λ̂ = 1 whenever the wheel turns: the baseline cuts the
    torque until the wheel nearly stops, then releases — a chattering effort the
    slip-velocity controller does not have."""
    c = comparison[0]["controllers"]
    sv, sr = c["slip velocity (exp. 5)"], c["slip ratio (λ* = 0.2)"]
    assert sr["effort_tv_right"] > 3 * sv["effort_tv_right"]
    assert sr["alpha_osc_right"] > 2 * sv["alpha_osc_right"]
    assert sr["alpha_ss_right"] < sv["alpha_ss_right"]
    assert sr["peak_force_n"] < sv["peak_force_n"]
