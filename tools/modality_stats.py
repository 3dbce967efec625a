"""Per-modality channel mean/std behind ``kernels.MODALITY_DEFAULT_NORM``.

Statistics over all pixels (invalid zeros included, as the network sees them)
of N default synthetic scenes (320x480) and the two real GMRP frames (cropped
690x920), every frame weighted equally. Prints the dict literal to paste.

    python tools/modality_stats.py            # 50 synthetic scenes
    python tools/modality_stats.py --scenes 200
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=50, help="synthetic scenes (default 50)")
    parser.add_argument("--gmrp", default=None,
                        help="GMRP sample folder (default: ../shared/data/gmrp or /work/shared)")
    args = parser.parse_args(argv)

    import kernels
    from edge.data.readers import open_dataset
    from edge.data.synthetic import SceneConfig, render_scene

    frames = [render_scene(SceneConfig(), seed, right=False) for seed in range(args.scenes)]
    from tests.helpers.shared_data import gmrp_dir

    frames += list(open_dataset(args.gmrp or gmrp_dir()))
    sums: dict[str, list[np.ndarray]] = {name: [] for name in kernels.MODALITY_CHANNELS}
    squares: dict[str, list[np.ndarray]] = {name: [] for name in kernels.MODALITY_CHANNELS}
    for frame in frames:
        dt = kernels.transform_disparity(frame.disparity, device="cpu")
        for name in kernels.MODALITY_CHANNELS:
            data = kernels.compute_modality(name, frame.disparity, frame.intrinsics,
                                            dt=dt).data.astype(np.float64)
            sums[name].append(data.mean(axis=(1, 2)))
            squares[name].append((data * data).mean(axis=(1, 2)))
    print(f"# {args.scenes} synthetic scenes + {len(frames) - args.scenes} GMRP frames")
    print("MODALITY_DEFAULT_NORM = {")
    for name in kernels.MODALITY_CHANNELS:
        mean = np.mean(sums[name], axis=0)
        std = np.sqrt(np.maximum(np.mean(squares[name], axis=0) - mean * mean, 1e-12))
        def fmt(values: np.ndarray) -> str:
            items = [f"{v:.3g}" for v in values]
            return f"({items[0]},)" if len(items) == 1 else f"({', '.join(items)})"

        print(f'    "{name}": ({fmt(mean)}, {fmt(std)}),')
    print("}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
