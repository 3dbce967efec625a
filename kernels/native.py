"""Build and locate the native ONNX Runtime library of ``DynamicChannelwiseConv`` (and of
``QLinearDynamicChannelwiseConv``, its INT8 form, and ``QLinearMixture``, the INT8 models'
short-K QLinearMatMul).

The kernel source is ``kernels/csrc/dynamic_channelwise_conv.cc`` (domain ``dfm``,
CPU execution provider; see the comment at its top for the op contract). It is
compiled on first use into the cache directory (``$DFM_EDGE_CACHE``, default
``~/.cache/dfm-edge``), never into the source tree, under a name that encodes
a hash of the source and the compiler flags plus the API version of the ONNX
Runtime headers it was built against::

    <cache>/native/dfm_ops-<sha256(source, flags)[:16]>-ortapi<N>.so

so an edited source or changed flags build a new library, and a build is
written to a temporary name and renamed (two processes building at once never
see a half-written file).

ONNX Runtime wheels ship no C headers; ``kernels/ort_headers.py`` finds them
(an explicit folder, ``ORT_INCLUDE_DIR``, an ``ORT_HOME`` release folder, the
cache, or the distribution's ``libonnxruntime-dev`` where its archive has it).

Start-up never compiles: the run path (``edge.runtime.create_session``) calls
``custom_op_library(build=False)``, which only looks in the cache (no
headers, compiler or network) and raises naming ``edge-kernels build-op``.

The public names of ``ort_headers`` (:func:`find_ort_headers`, :class:`OrtHeaders`,
:class:`NativeBuildError`, :data:`MIN_ORT_API_VERSION`) are importable from here too.

Compatibility: the library asks ONNX Runtime for C API version 17 (the
version that introduced ``KernelContext_ParallelFor``) whatever headers it was
compiled with, so headers of API version N >= 17 give a library that loads in
any onnxruntime >= 1.17 (headers of version N alone would only promise
runtimes >= N).

Environment:
    DFM_EDGE_CACHE: cache directory (default ``~/.cache/dfm-edge``).
    ORT_INCLUDE_DIR: folder holding ``onnxruntime_c_api.h`` (skips the fetch).
    ORT_HOME: an ONNX Runtime release folder (its ``include/``).
    CXX: C++ compiler to use (default: the first of g++, c++, clang++ on PATH).
    DFM_EDGE_NATIVE_ARCH: ``1`` builds with ``-march=native`` for this machine
        only (default: a portable x86-64-v2 / armv8-a build whose hot loops also
        carry an AVX2/FMA version picked at load time).

Tested by ``tests/kernels/test_native.py`` (parity in onnxruntime, the build cache).
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import re
import shlex
import shutil
import sys
from pathlib import Path

from kernels.cache import cache_root, content_key, publish
from kernels.ort_headers import (
    _BUILD_COMMAND,
    MIN_ORT_API_VERSION,
    NativeBuildError,
    OrtHeaders,
    _last_line,
    _run,
    find_ort_headers,
)

__all__ = [
    "MIN_ORT_API_VERSION",
    "NativeBuildError",
    "OrtHeaders",
    "SOURCE",
    "build_custom_op_library",
    "custom_op_library",
    "find_ort_headers",
    "library_info",
]

SOURCE: Path = Path(__file__).resolve().parent / "csrc" / "dynamic_channelwise_conv.cc"
"""The kernel's C++ source."""

_LIBRARY_STEM = "dfm_ops"
_RUNTIME_DISTRIBUTIONS = (
    "onnxruntime",
    "onnxruntime-gpu",
    "onnxruntime-openvino",
    "onnxruntime-directml",
    "onnxruntime-qnn",
)


def custom_op_library(*, build: bool = True) -> Path:
    """Path of the built native library, building it on first use.

    Register it with ``onnxruntime.SessionOptions.register_custom_ops_library``.
    A library built from the current source and flags is returned without
    looking for headers or a compiler; otherwise it is built (see
    :func:`build_custom_op_library`).

    Args:
        build: build the library when none exists; with False a missing
            library raises instead.

    Returns:
        Path of the shared library in ``<cache>/native/``.

    Raises:
        NativeBuildError: no library and ``build`` is False, or the build failed.
    """
    key = _source_key(_compile_flags())
    if os.environ.get("ORT_INCLUDE_DIR"):
        headers = find_ort_headers(fetch=False)
        path = _library_path(key, headers.api_version)
        if path.is_file():
            return path
    else:
        built = _built_libraries(key)
        if built:
            return built[-1]
    if not build:
        raise NativeBuildError(
            f"the native DynamicChannelwiseConv library is not built "
            f"(no {_LIBRARY_STEM}-{key}-ortapi*.so in {_native_dir()}); run '{_BUILD_COMMAND}'"
        )
    return build_custom_op_library()


def build_custom_op_library(
    *, force: bool = False, include_dir: str | os.PathLike[str] | None = None,
    verbose: bool = False, show: bool = False,
) -> Path:
    """Compile ``kernels/csrc/dynamic_channelwise_conv.cc`` into the cache.

    Args:
        force: rebuild even when a library for this source, flags and headers exists.
        include_dir: folder with the ONNX Runtime headers (``onnxruntime_c_api.h``);
            default: ``$ORT_INCLUDE_DIR``, the cached copy, or a Debian fetch.
        verbose: print the commands and the compiler's output to stderr.
        show: print the header route taken and the commands run to stderr
            (``edge-kernels build-op`` does).

    Returns:
        Path of the shared library.

    Raises:
        NativeBuildError: no compiler, no usable headers, an onnxruntime older
            than 1.17, or the compile failed; the message says what to do.
    """
    compiler = _compiler()
    headers = find_ort_headers(include_dir, verbose=verbose, show=show)
    if show:
        print(f"ONNX Runtime headers: {headers.include_dir} (API {headers.api_version}, "
              f"from {headers.origin})", file=sys.stderr)
    _check_runtime()
    flags = _compile_flags()
    path = _library_path(_source_key(flags), headers.api_version)
    if path.is_file() and not force:
        if show:
            print(f"already built: {path}", file=sys.stderr)
        return path
    command = [*compiler, *flags, f"-I{headers.include_dir}", str(SOURCE), "-o"]
    with publish(path, replace=True) as tmp:
        result = _run([*command, str(tmp)], verbose=verbose, timeout=600, echo=show)
        if result.returncode != 0:
            log = path.with_suffix(".log")
            log.write_text(shlex.join([*command, str(path)]) + "\n" + result.stdout
                           + result.stderr, encoding="utf-8")
            raise NativeBuildError(
                f"compiling {SOURCE.name} failed ({_first_error(result.stderr)}); full log in "
                f"{log}; fix the compiler setup and rerun '{_BUILD_COMMAND} --verbose'"
            )
        tmp.chmod(0o755)
    return path



def _check_runtime() -> None:
    """Fail early when the installed onnxruntime cannot load the library."""
    for name in _RUNTIME_DISTRIBUTIONS:
        try:
            version = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
        match = re.match(r"(\d+)\.(\d+)", version)
        if match and (int(match.group(1)), int(match.group(2))) < (1, MIN_ORT_API_VERSION):
            raise NativeBuildError(
                f"{name} {version} is older than 1.{MIN_ORT_API_VERSION} (the kernel uses "
                f"C API {MIN_ORT_API_VERSION}); upgrade it (pip install -U {name})"
            )
        return


_ELF_MACHINES = {3: "x86", 40: "arm", 62: "x86_64", 183: "aarch64", 243: "riscv64"}


def library_info() -> dict[str, object]:
    """What is built, for ``edge-doctor``: never builds, never looks for headers.

    Returns:
        ``{"built": bool, "path": str | None, "ort_api": int | None (the headers' API
        version it was compiled against; it asks the runtime for API 17), "arch": the
        ELF machine (``x86_64``, ``aarch64``), "directory": the cache folder,
        "other_builds": other ``dfm_ops-*.so`` files there (other sources or flags)}``.
    """
    try:
        key = _source_key(_compile_flags())
    except NativeBuildError:
        key = None
    built = _built_libraries(key) if key else []
    folder = _native_dir()
    others = sorted(str(p) for p in folder.glob(f"{_LIBRARY_STEM}-*.so")
                    if p not in built) if folder.is_dir() else []
    info: dict[str, object] = {"built": bool(built), "path": None, "ort_api": None,
                               "arch": None, "directory": str(folder), "other_builds": others}
    if built:
        path = built[-1]
        head = path.read_bytes()[:20]
        machine = int.from_bytes(head[18:20], "little") if head[:4] == b"\x7fELF" else None
        info.update(path=str(path), ort_api=int(path.stem.rsplit("ortapi", 1)[1]),
                    arch=_ELF_MACHINES.get(machine, str(machine)))
    return info


# --- compiler, flags, cache names --------------------------------------------------------


def _compiler() -> list[str]:
    env = os.environ.get("CXX")
    if env:
        words = shlex.split(env)
        if not words or shutil.which(words[0]) is None:
            raise NativeBuildError(
                f"CXX={env} is not an executable compiler; fix CXX or unset it and rerun "
                f"'{_BUILD_COMMAND}'"
            )
        return words
    for name in ("g++", "c++", "clang++"):
        found = shutil.which(name)
        if found:
            return [found]
    raise NativeBuildError(
        "no C++ compiler found (g++/c++/clang++); install one (apt-get install g++) "
        f"and run '{_BUILD_COMMAND}'"
    )


def _compile_flags() -> list[str]:
    system = platform.system()
    if system not in ("Linux", "Darwin"):
        raise NativeBuildError(
            f"building the native library is supported on Linux and macOS, not {system}; "
            "use the exporter's standard-op form instead"
        )
    flags = ["-std=c++17", "-O3", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra"]
    machine = platform.machine().lower()
    if os.environ.get("DFM_EDGE_NATIVE_ARCH", "0") not in ("", "0"):
        flags += ["-march=native", "-DDFM_NO_TARGET_CLONES"]
    elif machine in ("x86_64", "amd64"):
        flags += ["-march=x86-64-v2", "-mtune=generic"]
    elif machine in ("aarch64", "arm64") and system == "Linux":
        flags += ["-march=armv8-a"]
    if system == "Linux":
        flags += ["-Wl,-z,defs"]
    return flags


def _source_key(flags: list[str]) -> str:
    return content_key(SOURCE.read_bytes(), flags, platform.machine())


def _native_dir() -> Path:
    return cache_root() / "native"


def _library_path(key: str, api_version: int) -> Path:
    return _native_dir() / f"{_LIBRARY_STEM}-{key}-ortapi{api_version}.so"


def _built_libraries(key: str) -> list[Path]:
    """Libraries built from this source and flags, lowest header API version first."""
    folder = _native_dir()
    if not folder.is_dir():
        return []
    pattern = re.compile(rf"^{_LIBRARY_STEM}-{key}-ortapi(\d+)\.so$")
    found = []
    for path in folder.iterdir():
        match = pattern.match(path.name)
        if match and path.is_file():
            found.append((int(match.group(1)), path))
    return [path for _, path in sorted(found)]


# --- compiler output ---------------------------------------------------------------------


def _first_error(text: str) -> str:
    for line in text.splitlines():
        if "error" in line.lower():
            return line.strip()
    return _last_line(text)

