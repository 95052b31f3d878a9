"""The gate's chi-square quantile in plain Python agrees with scipy's to the last few bits."""

import math

import pytest
from scipy.special import chdtrc, chdtri

from fleetctl.estimation.chi_square import chi2_isf, chi2_sf


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 7, 30, 62, 125])
def test_survival_and_quantile_agree_with_scipy(dof: int) -> None:
    for x in (0.01, 0.5, 2.0, 10.0, 40.0, 150.0):
        assert chi2_sf(dof, x) == pytest.approx(chdtrc(dof, x), rel=1e-12, abs=1e-300)
    for tail in (1e-6, 1e-3, 0.05, 0.5, 0.9):
        assert chi2_isf(dof, tail) == pytest.approx(chdtri(dof, tail), rel=1e-13)


def test_known_values_and_bad_arguments() -> None:
    assert chi2_isf(2, 1e-3) == pytest.approx(-2.0 * math.log(1e-3), rel=1e-15)  # k = 2: exponential
    assert chi2_isf(1, 1e-3) == pytest.approx(10.827566170662733, rel=1e-14)  # the 3-range gate, N = 4: dof 1 and 2
    assert chi2_sf(3, 0.0) == 1.0
    with pytest.raises(ValueError, match="dof"):
        chi2_sf(0, 1.0)
    with pytest.raises(ValueError, match="tail"):
        chi2_isf(2, 1.0)
