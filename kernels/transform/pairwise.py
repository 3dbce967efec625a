"""numpy's summation order for one block, and the DT's peak window, written once for numba's CPU
and CUDA targets.

numpy sums a contiguous float64 array of ``n <= 128`` elements (its pairwise
block) with eight running sums over the multiples of eight, adds them as a
tree ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))`` and then the
remaining ``n % 8`` elements in order; below eight elements it adds them in
order. Summing in this order makes a kernel's float64 sums equal to the
numpy reference's to the last bit (the DT's strip plane and bin centres).

:func:`block_sum` and :func:`peak_window` are plain Python in numba's common
subset: ``cpu.py`` compiles them with ``njit``, ``cuda_line.py`` as CUDA device
functions. Tested by
``tests/kernels/test_transform.py`` (bit-identical to ``ndarray.sum``).
"""

from __future__ import annotations

__all__ = ["block_sum", "peak_window"]


def block_sum(a, lo, n):  # noqa: ANN001, ANN201 - compiled by numba for both targets
    """Sum of ``a[lo:lo + n]`` (float64, ``n <= 128``) in numpy's order (module docstring)."""
    if n < 8:
        s = 0.0
        for i in range(lo, lo + n):
            s += a[i]
        return s
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += a[lo + i]
        i += 1
    return s


def peak_window(acc, k, peak, win, n_bins, buf):  # noqa: ANN001, ANN201 - numba, both targets
    """Fill ``buf`` with the bin centres times the votes of strip ``k`` in the window of
    ``win`` bins either side of ``peak`` (clipped to ``[0, n_bins)``).

    ``acc``: (strips, n_bins) votes; ``buf``: float64 scratch of at least ``2 win + 1``.
    Returns (number of bins filled, their votes): the window's vote-weighted centre is
    ``sum(buf[:n]) / max(votes, 1)`` bins (the sum in numpy's order by the caller).
    """
    lo, hi = max(peak - win, 0), min(peak + win + 1, n_bins)
    weight = 0
    for b in range(lo, hi):
        buf[b - lo] = (b + 0.5) * acc[k, b]
        weight += acc[k, b]
    return hi - lo, weight
