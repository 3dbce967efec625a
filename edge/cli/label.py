"""edge-label: self-supervised labels from geometry for a dataset, a recording or a video.

Runs the geometry pipeline (no weights) over SRC and writes a labelled dataset that
edge-train reads: 255 = ignore where the geometry is unsure (holes, beyond the sure
range, near a threshold), a confidence image per frame, weak labels (the geometry's class
where the labels abstain) and a summary.
"""

from __future__ import annotations

import argparse
import json
import sys

from edge.cli import run_cli

EPILOG = """\
SRC: a dataset folder (GMRP, edge-synth, KITTI road), a recording (edge-run --record DIR)
or a side-by-side stereo video (with --rig).

writes under --out: rgb/, depth_u16/ (mm; stereo: the matched disparity as depth), right/
(stereo), label/ (0 background, 1 drivable, 2 anomaly, 255 ignore), confidence/ (255 sure,
0 no claim), weak/ (the geometry's class where label/ is 255, for edge-train --set
weak_weight=0.2; 255 on holes and near anomalies), camera.json (intrinsics, sensor, crop),
label.yaml (settings), summary.json (fractions labelled, ignored, weak). Frames keep the
size of the image as read: a reader's side crop is 255 in the labels. Exit codes: 0 done,
2 bad arguments or inputs.

examples:
  edge-label runs/drive --out data/drive-labels                  # a recording
  edge-label ../shared/data/gmrp --out data/gmrp-geo --max-range 8
  edge-label walk.mp4 --rig rig.yaml --out data/walk --frames 200
  edge-label data/synth --out data/synth-geo --set geometry.min_area=10
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="edge-label", description=__doc__, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("src", metavar="SRC", help="dataset folder, recording or stereo video")
    p.add_argument("--out", required=True, metavar="DIR", help="output dataset folder")
    p.add_argument("--rig", metavar="YAML", help="rig file (videos)")
    p.add_argument("--layout", default="auto", choices=("auto", "gmrp", "synthetic", "kitti"),
                   help="dataset layout of SRC (default auto)")
    p.add_argument("--frames", type=int, metavar="N", help="label at most N frames")
    p.add_argument("--margin", type=float, default=1.0, metavar="SIGMAS",
                   help="ignore drivable pixels this close to the ground threshold (default 1)")
    p.add_argument("--border", type=int, default=2, metavar="PX",
                   help="ignore this many pixels each side of the drivable boundary (default 2)")
    p.add_argument("--max-range", type=float, metavar="M",
                   help="ignore pixels farther than M metres (default: the sure range only)")
    p.add_argument("--disparity", choices=("auto", "stereo", "depth"),
                   help="disparity from: auto (given > depth > stereo), stereo, depth")
    p.add_argument("--set", dest="overrides", action="append", metavar="KEY=VALUE",
                   help="override (repeatable): geometry.<field>, dt.<field>, stereo.<field>")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        from edge.errors import ConfigError
        from edge.geometry.labels import LabelConfig
        from edge.overrides import parse_set_args
        from edge.pipeline.app import SourceSpec, pipeline_config
        from edge.pipeline.labeler import label_source

        if args.frames is not None and args.frames < 1:
            raise ConfigError(f"--frames {args.frames} must be >= 1")
        config = pipeline_config(parse_set_args(args.overrides), disparity=args.disparity)
        labels = LabelConfig(margin=args.margin, border=args.border, max_range=args.max_range)
        spec = SourceSpec(kind="path", value=args.src, layout=args.layout)
        summary = label_source(spec, args.out, rig=args.rig, config=config, labels=labels,
                               frames=args.frames, progress=not args.no_progress and not args.json)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            cls = summary["classes"]
            print(f"labelled {summary['frames']} frames into {summary['out']}: "
                  f"{100 * summary['labelled']:.1f}% of pixels labelled "
                  f"(background {100 * cls['background']:.1f}%, drivable "
                  f"{100 * cls['drivable']:.1f}%, anomaly {100 * cls['anomaly']:.2f}%), "
                  f"{100 * summary['ignored']:.1f}% ignored (255)")
        return 0

    return run_cli("edge-label", body)


if __name__ == "__main__":
    sys.exit(main())
