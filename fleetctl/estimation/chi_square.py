"""The chi-square distribution's upper quantile for whole degrees of freedom, in plain Python.

The multilateration gate (``estimation/multilateration.py``) needs x with P(chi2(k) > x) = tail
for k = 1 .. N - 2. ``scipy.special.chdtri`` gives it, but importing ``scipy.special`` takes
0.3-0.7 s on the 2-core test machine (``python -X importtime -c "import scipy.special"``), paid
by every flight process (every ``fleetctl ... --sim``, every sweep worker) for a handful of
numbers. For whole k the survival function has a closed form (the regularized upper incomplete
gamma function Q(k/2, x/2) by its recurrence Q(a + 1, h) = Q(a, h) + h^a e^-h / Gamma(a + 1),
from Q(1, h) = e^-h and Q(1/2, h) = erfc(sqrt h); Abramowitz & Stegun 26.4.4-26.4.5), and
bisection on it finds x to the last few bits: within 1e-13 of ``chdtri``
(tests/test_chi_square.py).
"""

from __future__ import annotations

import math
from functools import lru_cache

__all__ = ["chi2_isf", "chi2_sf"]

_BISECTIONS = 200  # far more than a double's 2^-52 needs: the loop stops when the bracket cannot shrink


def chi2_sf(dof: int, x: float) -> float:
    """P(chi2(dof) > x), ``dof`` >= 1 whole."""
    if dof < 1 or dof != int(dof):
        raise ValueError(f"dof: expected a whole number >= 1, got {dof!r}")
    if x <= 0.0:
        return 1.0
    h = 0.5 * x
    e = math.exp(-h)
    if dof % 2 == 0:  # from Q(1, h) = e^-h
        total, a, count = e, 1.0, dof // 2 - 1
    else:  # from Q(1/2, h) = erfc(sqrt h)
        total, a, count = math.erfc(math.sqrt(h)), 0.5, (dof - 1) // 2
    term = h**a * e / math.gamma(a + 1.0)  # h^a e^-h / Gamma(a + 1)
    for _ in range(count):  # up to Q(dof / 2, h)
        total += term
        a += 1.0
        term *= h / a
    return min(total, 1.0)


@lru_cache(maxsize=128)
def chi2_isf(dof: int, tail: float) -> float:
    """x with P(chi2(dof) > x) = ``tail`` (0 < tail < 1): the gate's limit."""
    if not 0.0 < tail < 1.0:
        raise ValueError(f"tail: expected a probability in (0, 1), got {tail!r}")
    lo, hi = 0.0, float(max(dof, 1))
    while chi2_sf(dof, hi) > tail:
        lo, hi = hi, 2.0 * hi
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if chi2_sf(dof, mid) > tail:
            lo = mid
        else:
            hi = mid
    return hi
