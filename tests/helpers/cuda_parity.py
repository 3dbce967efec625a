"""Run the CUDA kernels (under NUMBA_ENABLE_CUDASIM=1) beside the CPU ones; print JSON.

Executed in a subprocess by tests/kernels/test_transform_cuda.py because numba
reads NUMBA_ENABLE_CUDASIM when it is imported. Frames are small: the
simulator runs every CUDA thread in Python.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np


def main() -> int:
    import kernels
    from edge.data.synthetic import SceneConfig, render_scene
    from kernels.transform import cpu, cuda_line
    from kernels.transform import cuda as gpu
    from kernels.transform.road_line import _hough_line, _strip_plane

    cfg = SceneConfig(height=24, width=32, baseline=0.8, camera_height=(0.5, 0.7),
                      anomalies=(1, 2))
    frame = render_scene(cfg, 5, right=False)
    d = frame.disparity.copy()
    d[3, 4], d[7, 9], d[10, 2] = np.nan, np.inf, -2.0
    # fewer slopes than the defaults (64 instead of 256): the simulator runs every thread
    # of every Hough block in Python; the device search at the defaults is checked once
    opts = kernels.DTOptions(refine_iterations=2, n_slopes=64)
    out: dict[str, object] = {"cuda_available": kernels.cuda_available()}
    _pixels(out, d, opts)
    _line(out, d, kernels.DTOptions(), _hough_line, _strip_plane, cpu, gpu, cuda_line)
    intr = frame.intrinsics
    n_c = kernels.surface_normals(d, intr, device="cpu")
    n_g = kernels.surface_normals(d, intr, device="cuda")
    out["normals_max_diff"] = float(np.abs(n_c - n_g).max())
    n_dev = kernels.surface_normals(gpu.cuda.to_device(d), intr, device="cuda",
                                    output="device")
    out["normals_device_equal"] = bool(_on_device(n_dev)
                                       and np.array_equal(n_dev.copy_to_host(), n_g))
    _whole(out, d, opts, frame, gpu)
    from kernels import jit

    out["auto_device"] = jit.resolve_device("auto")      # what device="auto" runs on
    json.dump(out, sys.stdout)
    return 0


def _on_device(value: object) -> bool:
    """A device array: the CUDA array interface (the simulator's arrays: copy_to_host)."""
    return not isinstance(value, np.ndarray) and (
        hasattr(value, "__cuda_array_interface__") or hasattr(value, "copy_to_host"))


def _pixels(out: dict, d: np.ndarray, opts) -> None:  # noqa: ANN001
    """Per-pixel kernels: histogram and count, road sums, strip votes, apply."""
    from kernels.transform import cpu
    from kernels.transform import cuda as gpu

    hist_c = cpu._vdisparity(d, 1.0, opts.n_bins, opts.max_disparity, 1)
    hist_g = gpu.vdisparity(d, 1.0, opts.n_bins, opts.max_disparity, 1)
    hist_d, count = gpu.device_vdisparity(d, 1.0, opts.n_bins, opts.max_disparity, 2)
    out["hist_equal"] = bool(np.array_equal(hist_c, hist_g)) and bool(np.array_equal(
        cpu._vdisparity(d, 1.0, opts.n_bins, opts.max_disparity, 2), hist_d.copy_to_host()))
    out["count_equal"] = int(count.copy_to_host()[0]) == int(hist_d.copy_to_host().sum())
    out["hist_count"] = int(hist_g.sum())
    for stride in (1, 2):
        args = (8.0, 0.01, 0.3, 2.5, opts.max_disparity, stride)
        sums_c, sums_g = cpu._road_sums(d, *args), gpu.road_sums(d, *args)
        geometric = [0, 1, 2, 4, 5, 8]               # n, Su, Sv, Su2, Sv2, Suv: integers
        out[f"sums_geometric_equal_{stride}"] = bool(np.array_equal(sums_c[geometric],
                                                                    sums_g[geometric]))
        out[f"sums_rel_err_{stride}"] = float(np.max(np.abs(sums_c - sums_g)
                                                    / np.maximum(np.abs(sums_c), 1)))
        out[f"sums_n_{stride}"] = float(sums_g[0])
    votes_c = cpu._strip_votes(d, 0.8, 1.0, opts.n_bins, opts.max_disparity, 4, 2)
    votes_g = gpu.strip_votes(d, 0.8, 1.0, opts.n_bins, opts.max_disparity, 4, 2)
    out["votes_equal"] = bool(np.array_equal(votes_c, votes_g)) and int(votes_g.sum()) > 50
    t_c, m_c = cpu._apply(d, 8.0, 0.01, 0.3, 30.0, 0.01, 2.5, opts.max_disparity)
    t_g, m_g = gpu.apply(d, 8.0, 0.01, 0.3, 30.0, 0.01, 2.5, opts.max_disparity)
    out["apply_equal"] = bool(np.array_equal(t_c, t_g))
    out["mask_equal"] = bool(np.array_equal(m_c, m_g))


def _line(out: dict, d: np.ndarray, opts, hough, strip_plane, cpu, gpu, cuda_line  # noqa: ANN001
          ) -> None:
    """The road line and the strip plane searched on the device, default options."""
    hist = cpu._vdisparity(d, 1.0, opts.n_bins, opts.max_disparity, opts.fit_stride)
    hist_d, _ = gpu.device_vdisparity(d, 1.0, opts.n_bins, opts.max_disparity, opts.fit_stride)
    line_c, line_g = hough(hist, opts), cuda_line.device_line(hist_d, opts)
    out["line_cpu"], out["line_gpu"] = list(line_c), list(line_g)
    few = dataclasses.replace(opts, n_slopes=16)          # fewer simulated Hough blocks
    empty = gpu.device_vdisparity(np.zeros_like(d), 1.0, few.n_bins, few.max_disparity, 1)
    out["line_none_without_votes"] = cuda_line.device_line(empty[0], few) is None
    planes = []
    for c1 in (line_c[1], 0.8):
        votes = cpu._strip_votes(d, c1, 1.0, opts.n_bins, opts.max_disparity, 4, 2)
        acc = gpu.device_strip_votes(d, c1, 1.0, opts.n_bins, opts.max_disparity, 4, 2)
        p_c, p_g = strip_plane(votes, c1, d.shape, opts), cuda_line.device_strip_plane(
            acc, d.shape, opts)
        planes.append([None if p is None else list(map(float, p)) for p in (p_c, p_g)])
    out["strip_planes"] = planes


def _whole(out: dict, d: np.ndarray, opts, frame, gpu) -> None:  # noqa: ANN001
    """The whole DT: free roll and fixed roll, host and device outputs, device input."""
    import kernels

    dt_c = kernels.transform_disparity(d, device="cpu", options=opts)
    dt_g = kernels.transform_disparity(d, device="cuda", options=opts)
    out["dt_status"] = [dt_c.status, dt_g.status]
    out["dt_device"] = dt_g.device
    out["dt_roll_diff"] = abs(dt_c.roll - dt_g.roll)
    out["dt_coeffs_diff"] = float(np.max(np.abs(np.subtract(dt_c.coeffs, dt_g.coeffs))))
    out["dt_tdisp_equal"] = bool(np.array_equal(dt_c.tdisp, dt_g.tdisp))
    out["dt_mask_equal"] = bool(np.array_equal(dt_c.road_mask, dt_g.road_mask))
    out["dt_inliers"] = [dt_c.inliers, dt_g.inliers]
    out["dt_roll_error_deg"] = abs(math.degrees(dt_g.roll - frame.truth.roll))
    fixed_c = kernels.transform_disparity(d, device="cpu", options=opts, roll=0.05)
    fixed_g = kernels.transform_disparity(d, device="cuda", options=opts, roll=0.05)
    out["fixed_equal"] = bool(np.array_equal(fixed_c.tdisp, fixed_g.tdisp)
                              and fixed_c.coeffs == fixed_g.coeffs)
    on_gpu = kernels.transform_disparity(gpu.cuda.to_device(d), device="cuda", options=opts,
                                         output="device")
    out["device_output"] = bool(_on_device(on_gpu.tdisp)
                                and _on_device(on_gpu.road_mask))
    out["device_output_equal"] = bool(np.array_equal(on_gpu.tdisp.copy_to_host(), dt_g.tdisp)
                                      and on_gpu.roll == dt_g.roll)
    flat = kernels.transform_disparity(np.zeros_like(d), device="cuda", options=opts,
                                       road=(dt_c.coeffs[0], dt_c.coeffs[1]), output="device")
    out["rig_road_device"] = bool(_on_device(flat.tdisp)
                                  and flat.status.endswith("rig road model used"))


if __name__ == "__main__":
    sys.exit(main())
