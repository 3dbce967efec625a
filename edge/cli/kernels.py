"""edge-kernels: build and inspect the project's kernels (native ONNX Runtime op library)."""

from __future__ import annotations

import argparse
import sys

from edge.cli import run_cli
from edge.errors import BackendError

EPILOG = """\
examples:
  edge-kernels build-op                      # build (or find) the native op library, print its path
  edge-kernels build-op --force --verbose    # rebuild, showing the commands
  edge-kernels build-op --include-dir /opt/onnxruntime/include
"""

BUILD_OP_EPILOG = """\
The library (DynamicChannelwiseConv, domain dfm) is built into $DFM_EDGE_CACHE/native
(default ~/.cache/dfm-edge/native). ONNX Runtime headers come from --include-dir,
$ORT_INCLUDE_DIR, a cached copy, or Debian's libonnxruntime-dev (fetched with apt-get
into the cache; the system is not changed).

examples:
  edge-kernels build-op
  ORT_INCLUDE_DIR=$HOME/onnxruntime-linux-x64-1.20.1/include edge-kernels build-op --force
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="edge-kernels", description=__doc__, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser(
        "build-op", help="build the native DynamicChannelwiseConv library for ONNX Runtime",
        description="Build the native DynamicChannelwiseConv ONNX Runtime library (or find "
                    "the one already built) and print its path.",
        epilog=BUILD_OP_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("--force", action="store_true",
                   help="rebuild even if a library for this source and headers exists")
    b.add_argument("--include-dir", metavar="DIR", default=None,
                   help="folder with onnxruntime_c_api.h (default: $ORT_INCLUDE_DIR, the "
                        "cached copy, or a Debian fetch)")
    b.add_argument("--verbose", action="store_true",
                   help="print the apt and compiler commands and their output (stderr)")
    b.set_defaults(handler=_build_op)
    return p


def _build_op(args: argparse.Namespace) -> int:
    import edge._kernels  # noqa: F401  (BackendError if 'kernels' is PyPI's package, not ours)
    from kernels.native import NativeBuildError, build_custom_op_library

    try:
        path = build_custom_op_library(force=args.force, include_dir=args.include_dir,
                                       verbose=args.verbose)
    except NativeBuildError as exc:
        raise BackendError(str(exc)) from exc
    print(path)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_cli("edge-kernels", lambda: args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
