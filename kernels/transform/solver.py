"""The closed-form road fit of Fan et al. (T-ITS; BRIEF §5; paper Eq. 2-3) on road sums.

:func:`_solve` takes the ten sums of ``cpu._road_sums`` / ``cuda.road_sums``
(n, Su, Sv, Sd, Su2, Sv2, Sdu, Sdv, Suv, Sdd, centred coordinates): theta
solves ``A sin(2 theta) + B cos(2 theta) + C = 0``, the root minimising
E(theta) (Eq. 2) is kept, then ``a = (T^T T)^-1 T^T d`` (Eq. 3); with a
given roll only ``a`` is solved. :func:`_truncated_std_ratio` turns the RMS
residual of a clipped inlier window into a noise std (stage 4 of
``kernels/transform/__init__.py``). Host scalar math; :func:`_solve` is
compiled by numba (CPU), for both backends.

Tested by ``tests/kernels/test_transform.py`` (against the numpy reference
``tests/helpers/dt_reference.py`` and synthetic ground truth).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# importing kernels.jit applies DFM_EDGE_NUMBA_CACHE before the decorator binds the cache
from kernels import jit as _jit  # noqa: F401

__all__: list[str] = []     # private to kernels.transform: _solve, _truncated_std_ratio


def _truncated_std_ratio(k: float) -> float:
    """Std of a unit normal truncated to [-k, k] (< 1): corrects RMS residuals of a window."""
    if k > 8.0:
        return 1.0
    phi = math.exp(-0.5 * k * k) / math.sqrt(2.0 * math.pi)
    mass = math.erf(k / math.sqrt(2.0))
    return math.sqrt(max(1.0 - 2.0 * k * phi / mass, 1e-12))


@njit(cache=True)
def _solve(sums: np.ndarray, roll: float | None) -> tuple[float, float, float, float] | None:
    """Closed-form theta (BRIEF §5) and a on the (10,) float64 sums; None when singular.

    Compiled by numba: ~2.4 us a call with numba's dispatch, against ~8 us
    in Python, seven times a frame. ``roll`` None fits theta.

    Returns:
        (theta, a0 in centred coordinates, a1, mean squared residual E/n).
    """
    n, su, sv, sd, su2 = sums[0], sums[1], sums[2], sums[3], sums[4]
    sv2, sdu, sdv, suv, sdd = sums[5], sums[6], sums[7], sums[8], sums[9]
    if n < 3:
        return None
    if roll is None:
        b0 = (sd * sd * (sv2 + su2) - 2 * sd * (sv * sdv + su * sdu)
              + n * (sdv * sdv + sdu * sdu)) / 2
        b1 = (sd * sd * (sv2 - su2) + 2 * sd * (su * sdu - sv * sdv)
              + n * (sdv * sdv - sdu * sdu)) / 2
        b2 = -sd * sd * suv + sd * (sv * sdu + su * sdv) - n * sdv * sdu
        g0 = (n * sv2 + n * su2 - sv * sv - su * su) / 2
        g1 = (n * sv2 - n * su2 - sv * sv + su * su) / 2
        g2 = sv * su - n * suv
        big_a = b1 * g0 - b0 * g1
        big_b = b0 * g2 - b2 * g0
        big_c = b1 * g2 - b2 * g1
        radius = math.hypot(big_a, big_b)
        psi = math.atan2(big_a, big_b)
        spread = math.acos(max(-1.0, min(1.0, -big_c / radius))) if radius > 0 else 0.0
        theta = 0.0
        best = -math.inf
        for phi in (psi + spread, psi - spread):
            # wrap to [-pi/2, pi/2] (math.remainder's value: phi / 2 is within
            # [-pi, pi], so only 0 or +-pi is taken off, and exactly)
            half = phi / 2.0
            cand = half - math.pi * round(half / math.pi)
            num = b0 + b1 * math.cos(2 * cand) + b2 * math.sin(2 * cand)
            den = g0 + g1 * math.cos(2 * cand) + g2 * math.sin(2 * cand)
            if den > 0 and num / den > best:
                best = num / den
                theta = cand
        if best == -math.inf:
            return None
    else:
        theta = float(roll)
    c, s = math.cos(theta), math.sin(theta)
    sw = c * sv - s * su
    sdw = c * sdv - s * sdu
    sww = c * c * sv2 - 2 * c * s * suv + s * s * su2
    det = n * sww - sw * sw
    if not det > 1e-9 * n * n:
        return None
    a1 = (n * sdw - sw * sd) / det
    a0c = (sd - a1 * sw) / n
    energy = sdd - (sww * sd * sd - 2 * sw * sd * sdw + n * sdw * sdw) / det
    return theta, a0c, a1, max(energy, 0.0) / n
