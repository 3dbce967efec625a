"""numpy's summation order for one block, written once for numba's CPU and CUDA targets.

numpy sums a contiguous float64 array of ``n <= 128`` elements (its pairwise
block) with eight running sums over the multiples of eight, adds them as a
tree ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))`` and then the
remaining ``n % 8`` elements in order; below eight elements it adds them in
order. Summing in this order makes a kernel's float64 sums equal to the
numpy reference's to the last bit (the DT's strip plane and bin centres).

:func:`block_sum` is plain Python in numba's common subset: ``cpu.py`` compiles
it with ``njit``, ``cuda_line.py`` as a CUDA device function. Tested by
``tests/kernels/test_transform.py`` (bit-identical to ``ndarray.sum``).
"""

from __future__ import annotations

__all__ = ["block_sum"]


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
