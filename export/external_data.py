"""Saving model files with their weights in a page-aligned external-data file.

ONNX Runtime's CPU provider memory-maps an external initializer instead of
copying it when its offset is a multiple of the allocation granularity (4096
bytes on Linux). A model with embedded weights is worse off twice: the parsed
protobuf holds every weight for the whole session load, beside the session's
own copies (ORT_ENABLE_ALL's NCHWc layout transformer writes re-ordered Conv
weights). Measured with ``tools/bench_memory.py`` on DFM-RTFNet (E,
RTFNet-50, 320 x 480, 793 MiB of weights, ORT 1.32, 2 threads): peak resident
memory of load + 3 forwards 1844 MiB embedded, 1133 MiB from the aligned
external file, the same kernels and outputs. So models whose weights reach
:data:`EXTERNAL_WEIGHTS_BYTES` are saved as ``<name>.onnx`` + ``<name>.onnx.data``
(the two files travel together); smaller ones stay one file (a few MiB of
protobuf cost nothing). Every initializer of at least
:data:`MIN_TENSOR_BYTES` goes to the data file, each at a 4096-aligned
offset (zero padding between tensors); smaller ones stay in the protobuf.

Tested by ``tests/export/test_external_data.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import onnx
from onnx import numpy_helper

__all__ = ["ALIGNMENT", "EXTERNAL_WEIGHTS_BYTES", "MIN_TENSOR_BYTES", "initializer_bytes",
           "save_model"]

#: offset alignment of every external tensor (Linux's mmap granularity)
ALIGNMENT = 4096
#: models with at least this many initializer bytes get an external-data file
EXTERNAL_WEIGHTS_BYTES = 64 * 2**20
#: initializers below this size stay inside the protobuf
MIN_TENSOR_BYTES = 1024


def _nbytes(t: onnx.TensorProto) -> int:
    if t.data_location == onnx.TensorProto.EXTERNAL:
        return int({e.key: e.value for e in t.external_data}.get("length", 0))
    return len(t.raw_data) if t.HasField("raw_data") else numpy_helper.to_array(t).nbytes


def initializer_bytes(proto: onnx.ModelProto) -> int:
    """Bytes of the main graph's initializers (embedded or external), as stored."""
    return sum(_nbytes(t) for t in proto.graph.initializer)


def save_model(proto: onnx.ModelProto, path: str | os.PathLike[str], *,
               external: bool | None = None) -> bool:
    """Save ``proto`` to ``path``; large weights into ``path.name + '.data'``, aligned.

    Args:
        proto: the model. When saved externally its big initializers are
            rewritten in place to refer to the data file (as ``onnx.save`` with
            external data does): keep using it for the graph, not the weights.
        path: the ``.onnx`` file; the data file is written beside it.
        external: force the choice; default: weights >= :data:`EXTERNAL_WEIGHTS_BYTES`
            (or a protobuf over 2 GB, which cannot be one file).

    Returns:
        True when an external-data file was written.
    """
    path = Path(path)
    if external is None:
        size = proto.ByteSize()
        external = (size < 0 or size > 2**31 - 1
                    or initializer_bytes(proto) >= EXTERNAL_WEIGHTS_BYTES)
    if not external:
        onnx.save_model(proto, str(path))
        return False
    data = path.with_name(path.name + ".data")
    with open(data, "wb") as f:
        for t in proto.graph.initializer:
            if t.data_location == onnx.TensorProto.EXTERNAL or _nbytes(t) < MIN_TENSOR_BYTES:
                continue
            raw = t.raw_data if t.HasField("raw_data") else numpy_helper.to_array(t).tobytes()
            f.write(b"\0" * (-f.tell() % ALIGNMENT))
            offset = f.tell()
            f.write(raw)
            for field in ("raw_data", "float_data", "int32_data", "int64_data", "double_data",
                          "uint64_data", "string_data"):
                t.ClearField(field)
            del t.external_data[:]
            for key, value in (("location", data.name), ("offset", str(offset)),
                               ("length", str(len(raw)))):
                entry = t.external_data.add()
                entry.key, entry.value = key, value
            t.data_location = onnx.TensorProto.EXTERNAL
    onnx.save_model(proto, str(path))
    return True
