"""The paper's discrete LQR controller, ``u[k] = −K x[k]`` at 100 Hz (eqs. 30–38)."""

from __future__ import annotations

import functools

import numpy as np

from twin.model import (
    PAPER_K_PITCH,
    PAPER_K_ROLL,
    derived_model,
    design_lqr,
    paper_model,
)
from twin.params import Params


def printed_gain() -> np.ndarray:
    """K of eq. 38 as published (four decimals), 2×6."""
    k = np.zeros((2, 6))
    k[0, 0:3] = PAPER_K_ROLL
    k[1, 3:6] = PAPER_K_PITCH
    return k


def lqr_gain(params: Params) -> np.ndarray:
    """The 'lqr' controller's gain, per ``params.lqr.gain_source`` (2×6, a new array).

    The design (linearization and DARE, a few ms) is kept for the last few parameter
    sets: a study makes one controller per run, mostly with the same model.
    """
    return _designed_gain(params).copy()


@functools.lru_cache(maxsize=16)
def _designed_gain(params: Params) -> np.ndarray:
    source = params.lqr.gain_source
    if source == "printed":
        return printed_gain()
    model = paper_model() if source == "paper-model" else derived_model(params)
    return design_lqr(model, params).K


class StateFeedback:
    """``u = clip(−K x, −1, 1)``: duties from the 6-state (estimate) in the paper's order."""

    name = "lqr"

    def __init__(self, gain: np.ndarray) -> None:
        self.K = np.array(gain, dtype=float)
        self.K.flags.writeable = False
        if self.K.shape != (2, 6):
            raise ValueError(f"state-feedback gain must be 2x6, got {self.K.shape}")

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Duties [duty_rw, duty_wheel] in [-1, 1] for state ``x``."""
        return np.clip(-self.K @ x, -1.0, 1.0)
