"""Type stubs of the native extension (crates/traction-py)."""

import numpy as np
import numpy.typing as npt

__version__: str

def validate_scenario(toml: str) -> str:
    """Validate a scenario; return it resolved with defaults as JSON. ValueError names the field."""

def default_scenario() -> str:
    """The default scenario as JSON."""

def simulate(toml: str, seed: int) -> dict[str, npt.NDArray[np.float64]]:
    """Simulate one run; columns at the control rate."""

def simulate_batch(tomls: list[str], seeds: list[int]) -> list[dict[str, npt.NDArray[np.float64]]]:
    """Simulate many (scenario, seed) jobs in parallel on all cores."""

def magic_formula(
    b: float, c: float, d: float, e: float, slip: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """μ(κ) of the Magic Formula (eq. 1)."""

def magic_formula_slope(
    b: float, c: float, d: float, e: float, slip: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """dμ/dκ of the Magic Formula."""

def magic_formula_peak(b: float, c: float, d: float, e: float) -> tuple[float, float]:
    """(κ_peak, μ_peak)."""

def dare_scalar(phi: float, q: float, r: float) -> float | None:
    """Prior covariance of the scalar filter DARE."""

def dare_2x2(
    f: npt.NDArray[np.float64], h: npt.NDArray[np.float64], q: npt.NDArray[np.float64], r: float
) -> list[list[float]] | None:
    """Prior covariance of the 2-state filter DARE (doubling algorithm)."""

def estimate_offline(
    config_json: str,
    t: npt.NDArray[np.float64],
    omega: npt.NDArray[np.float64],
    input: npt.NDArray[np.float64],
    accel: npt.NDArray[np.float64],
    pitch: npt.NDArray[np.float64] | None = None,
) -> dict[str, npt.NDArray[np.float64]]:
    """Run one wheel's estimation chain over a log on one timeline."""
