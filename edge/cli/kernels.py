"""edge-kernels: build and inspect the project's kernels (numba geometry kernels,
native ONNX Runtime op library)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

from edge.cli import run_cli
from edge.errors import BackendError, InputError

EPILOG = """\
examples:
  edge-kernels precompile                    # compile the numba geometry kernels into the cache
  edge-kernels precompile --cache-dir /var/cache/dfm-edge/numba
  edge-kernels info --json                   # numba version, cache dir, CUDA availability
  edge-kernels build-op                      # build (or find) the native op library, print its path
  edge-kernels build-op --force --verbose    # rebuild, showing the commands
  edge-kernels build-op --include-dir /opt/onnxruntime/include
  edge-kernels build-op --cuda --arch 87        # the CUDA build for a Jetson Orin (nvcc)
"""

PRECOMPILE_EPILOG = """\
Compiles every numba geometry kernel (transformed disparity, normals, elevation, HHA,
depth <-> disparity) for the float32 signatures the pipeline uses and stores the machine
code in numba's cache, so the first frame after boot pays no JIT. The cache directory is
--cache-dir, else $DFM_EDGE_NUMBA_CACHE, else $NUMBA_CACHE_DIR, else numba's default
(__pycache__ beside the kernel sources). The pipeline must use the same directory:
export DFM_EDGE_NUMBA_CACHE=<dir> for it too.

examples:
  edge-kernels precompile
  DFM_EDGE_NUMBA_CACHE=/var/cache/dfm-edge/numba edge-kernels precompile --cuda
"""

BUILD_OP_EPILOG = """\
The library (DynamicChannelwiseConv and the INT8 models' QLinearDynamicChannelwiseConv
and QLinearMixture, domain dfm) is built into $DFM_EDGE_CACHE/native (default
~/.cache/dfm-edge/native).
ONNX Runtime headers come from, in order: --include-dir, $ORT_INCLUDE_DIR,
$ORT_HOME/include (an ONNX Runtime release folder), a cached copy, or the package
libonnxruntime-dev where the system's archive has it
(Debian: trixie from the system's mirror; fetched with apt-get into the cache, the
system is not changed). The route taken and the commands run are printed to stderr.
edge-run and the other run-path commands never build: run this once after install.

--cuda builds the CUDA variant instead (kernels/cuda_build.py): the same CPU kernel plus
a CUDAExecutionProvider kernel, compiled with nvcc for --arch (default 87,90 plus the
local GPU's; $DFM_EDGE_CUDA_ARCHS). Sessions on CUDA or TensorRT load that one.

examples:
  edge-kernels build-op
  edge-kernels build-op --cuda --arch 87,90
  ORT_HOME=$HOME/onnxruntime-linux-aarch64-1.20.1 edge-kernels build-op
  ORT_INCLUDE_DIR=$HOME/onnxruntime-linux-x64-1.20.1/include edge-kernels build-op --force
"""

def _add_precompile(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "precompile", help="compile the numba geometry kernels ahead of time",
        description="Compile (or load from numba's cache) every geometry kernel.",
        epilog=PRECOMPILE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cache-dir", metavar="DIR", default=None,
                   help="numba cache directory (default: $DFM_EDGE_NUMBA_CACHE or numba's)")
    cuda = p.add_mutually_exclusive_group()
    cuda.add_argument("--cuda", dest="cuda", action="store_true", default=None,
                      help="also compile the CUDA kernels, or fail without a GPU (default: "
                           "compile them when numba sees a GPU)")
    cuda.add_argument("--no-cuda", dest="cuda", action="store_false",
                      help="CPU kernels only")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(handler=_precompile)


def _add_info(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "info", help="print numba version, cache directory and CUDA availability",
        description="What the geometry kernels will run with on this machine.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  edge-kernels info\n  edge-kernels info --json\n")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=_info)


def _add_build_op(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser(
        "build-op", help="build the native DynamicChannelwiseConv library for ONNX Runtime",
        description="Build the native DynamicChannelwiseConv ONNX Runtime library (or find "
                    "the one already built) and print its path.",
        epilog=BUILD_OP_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("--force", action="store_true",
                   help="rebuild even if a library for this source and headers exists")
    b.add_argument("--include-dir", metavar="DIR", default=None,
                   help="folder with onnxruntime_c_api.h (default: $ORT_INCLUDE_DIR, "
                        "$ORT_HOME/include, the cached copy, or the distribution package)")
    b.add_argument("--verbose", action="store_true",
                   help="print the apt and compiler commands and their output (stderr)")
    b.add_argument("--cuda", action="store_true",
                   help="build the CUDA variant (CPU + CUDAExecutionProvider kernels) with nvcc")
    b.add_argument("--arch", metavar="LIST", default=None,
                   help="with --cuda: GPU architectures, e.g. 87,90 (default: 87,90 plus the "
                        "local GPU's, or $DFM_EDGE_CUDA_ARCHS)")
    b.set_defaults(handler=_build_op)


# one function per subcommand: it adds its subparser and sets ``handler``
SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_precompile, _add_info, _add_build_op)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="edge-kernels", description=__doc__, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in SUBCOMMANDS:
        add(sub)
    return p


def _precompile(args: argparse.Namespace) -> int:
    from edge._kernels import kernels

    if args.cache_dir is not None:
        try:
            kernels.configure_cache(args.cache_dir)
        except OSError as exc:
            raise InputError(f"--cache-dir {args.cache_dir}: cannot create or write it "
                             f"({exc.strerror}); pick a writable directory") from None
    if args.cuda and not kernels.cuda_available():
        raise InputError("--cuda: numba sees no CUDA GPU; drop --cuda, or set "
                         "NUMBA_ENABLE_CUDASIM=1 to use the simulator")
    report = kernels.precompile(cuda=args.cuda)
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        print()
        return 0
    n_sig = sum(len(sigs) for sigs in report["kernels"].values())
    print(f"{len(report['kernels'])} kernels ready ({n_sig} signatures"
          f"{', CUDA too' if report['cuda'] else ''}; compiled or loaded from the cache) "
          f"in {report['seconds']:.1f} s")
    print(f"cache: {report['cache_dir']}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from edge._kernels import kernels

    info = kernels.numba_info()
    if args.json:
        json.dump(info, sys.stdout, indent=2)
        print()
        return 0
    print(f"numba {info['numba']}, {info['threads']} threads "
          f"(threading layer requested: {info['threading_layer']})")
    print(f"cache dir: {info['cache_dir'] or '__pycache__ beside the kernel sources (default)'}"
          + (f"  [DFM_EDGE_NUMBA_CACHE={info['cache_env']}]" if info["cache_env"] else ""))
    device = f", {info['cuda_device']}" if info["cuda_device"] else ""
    print(f"CUDA: {'yes' + device if info['cuda_available'] else 'no'}"
          + (" (simulator)" if info["cuda_simulator"] else ""))
    return 0


def _build_op(args: argparse.Namespace) -> int:
    import edge._kernels  # noqa: F401  (BackendError if 'kernels' is PyPI's package, not ours)
    from kernels.native import NativeBuildError, build_custom_op_library

    if args.arch is not None and not args.cuda:
        raise InputError("--arch applies to the CUDA build only; add --cuda")
    try:
        if args.cuda:
            from kernels.cuda_build import build_cuda_op_library

            try:
                path = build_cuda_op_library(arches=args.arch, force=args.force,
                                             include_dir=args.include_dir, verbose=args.verbose)
            except ValueError as exc:
                raise InputError(f"--arch {args.arch}: {exc}") from None
        else:
            path = build_custom_op_library(force=args.force, include_dir=args.include_dir,
                                           verbose=args.verbose, show=True)
    except NativeBuildError as exc:
        raise BackendError(str(exc)) from exc
    print(path)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_cli("edge-kernels", lambda: args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
