"""edrm's matrix exponential against scipy's, on the matrices the controllers discretise and on harder ones."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import edrm
from edrm._expm import expm


def _close(matrix: np.ndarray, tolerance: float) -> bool:
    """Whether edrm's expm and scipy's agree to ``tolerance`` relative to the largest entry."""
    expected = scipy.linalg.expm(matrix)
    return float(np.abs(expm(matrix) - expected).max()) <= tolerance * float(np.abs(expected).max())


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 0.1, 1.0, 10.0])
def test_expm_agrees_with_scipy(scale):
    rng = np.random.default_rng(7)
    for size in (1, 2, 3, 5, 8):
        assert _close(scale * rng.standard_normal((size, size)), 1e-15 if scale <= 0.1 else 1e-11)


def test_expm_of_the_paper_reference_model_and_of_a_stiff_block():
    built = edrm.scenarios.paper().build()
    a = built.reference_model.state_matrix
    for interval in (1e-4, 1e-3, 1e-2):  # a control period and longer
        assert _close(a * interval, 1e-14)
    stiff = np.array([[0.0, 1.0], [-(800.0**2), -2 * 800.0]]) * 1e-3  # poles at -800 rad/s over one 1 ms period
    assert _close(stiff, 1e-12)
    assert np.allclose(expm(np.zeros((3, 3))), np.eye(3), rtol=0.0, atol=1e-15)
    controller = built.controller
    a_f, b_f = controller._filter
    block = np.zeros((a_f.shape[0] + 1, a_f.shape[0] + 1))
    block[:-1, :-1], block[:-1, -1] = a_f, b_f
    assert _close(block * built.options.period, 1e-15)  # the corrective filter's zero-order hold
