"""Benchmark: peak resident memory and latency of ONNX Runtime CPU sessions per memory setting.

Every (setting, model) pair runs in a FRESH process (peak RSS is per process):
the child imports onnxruntime and numpy, reads its baseline, then inside
:class:`edge.profile.memory.MemoryProbe` creates one session with
``create_session(model, threads=..., memory=SessionMemory(...))`` and runs
the warm-up forwards; the probe's reading (``VmHWM`` after ``clear_refs``,
minus the resident set before the load) is the figure. The child also
reports the high-water mark right after session creation (load peak) and
the resident set after the forwards (steady). ``--rounds`` passes over all
pairs (start rotated) keep the largest reading.

Latency: per precision, one process (this one) holds a session of every
setting and times ``--iters`` forwards of each round-robin (start rotated
every round, one warm-up forward each first); min and median per setting.
``env-arena`` is left out there (the environment's arena is process-wide).
Weight bytes are the sum of the model's initializers.

Setting ``external-data`` runs the same options on a copy of the model whose
initializers sit in an external-data file at 4096-byte aligned offsets (the
alignment ONNX Runtime needs to memory-map them instead of copying).

Not part of CI. Run from the repository root:

    python tools/bench_memory.py --fp32 e50.onnx --int8 e50.int8.onnx     # every setting
    python tools/bench_memory.py --fp32 e50.onnx --settings ort-defaults,default --rounds 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the tools folder is not a package: make the repository importable when run as a script
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

#: ONNX Runtime's own defaults (what create_session set before tools/bench_memory.py)
ORT_DEFAULTS = {"cpu_arena": True, "mem_pattern": True, "prepacking": True,
                "env_arena": False, "optimization": "all"}

#: name -> SessionMemory fields over ORT_DEFAULTS (``external``: the model saved with its
#: weights in the aligned external-data file; ``project``: edge.runtime.DEFAULT_MEMORY)
SETTINGS: dict[str, dict] = {
    "ort-defaults": {},
    "default": {"project": True, "external": True},   # what edge-export + edge-run now do
    "no-arena": {"cpu_arena": False},
    "no-mem-pattern": {"mem_pattern": False},
    "no-arena-no-pattern": {"cpu_arena": False, "mem_pattern": False},
    "no-prepacking": {"prepacking": False},
    "env-arena": {"env_arena": True},
    "opt-extended": {"optimization": "extended"},
    "opt-basic": {"optimization": "basic"},
    "external-data": {"external": True},
    "external-no-arena": {"external": True, "cpu_arena": False},
    "external-no-pattern": {"external": True, "mem_pattern": False},
    "external-no-arena-no-pattern": {"external": True, "cpu_arena": False, "mem_pattern": False},
    "external-no-prepacking": {"external": True, "prepacking": False},
    "external-opt-basic": {"external": True, "optimization": "basic"},
}


def _memory(setting: dict):
    """The SessionMemory of a SETTINGS entry."""
    from edge.runtime import DEFAULT_MEMORY, SessionMemory

    if setting.get("project"):
        return DEFAULT_MEMORY
    return SessionMemory(**{**ORT_DEFAULTS, **{k: v for k, v in setting.items()
                                               if k != "external"}})


def _feed(model: str | Path) -> dict:
    """Seeded random ``rgb`` / ``second`` inputs at the model's size (its metadata)."""
    import numpy as np

    from edge.metadata import ModelMetadata
    from edge.runtime import read_model_header

    meta = ModelMetadata.from_props(read_model_header(model).metadata)
    rng = np.random.default_rng(0)
    h, w = meta.input_height, meta.input_width
    return {"rgb": rng.standard_normal((1, 3, h, w), dtype=np.float32),
            "second": rng.standard_normal((1, meta.second_channels, h, w), dtype=np.float32)}


def _child(model: str, setting: dict, threads: int, warmup: int) -> dict:
    """Run in the fresh process: one session and ``warmup`` forwards under the probe."""
    import onnxruntime  # noqa: F401 - imported before the baseline on purpose

    from edge.profile.memory import MemoryProbe, current_rss_bytes, peak_rss_bytes
    from edge.runtime import create_session

    feed = _feed(model)
    memory = _memory(setting)
    with MemoryProbe("cpu", "ort") as probe:
        t0 = time.perf_counter()
        session = create_session(model, threads=threads, memory=memory)
        load_s = time.perf_counter() - t0
        load_peak = peak_rss_bytes()
        for _ in range(warmup):
            session.run(None, feed)
    start = probe.baseline_bytes
    return {"peak_bytes": probe.reading.peak_bytes,
            "load_peak_bytes": None if load_peak is None else load_peak - start,
            "steady_bytes": (current_rss_bytes() or 0) - start, "load_s": load_s,
            "memory": memory.to_dict()}


def weight_bytes(path: Path) -> int:
    """Sum of the model's initializer bytes (embedded or external)."""
    import onnx

    from export.external_data import initializer_bytes

    return initializer_bytes(onnx.load(str(path), load_external_data=False))


def external_copy(src: Path, out: Path) -> Path:
    """``src`` saved as ``export.external_data.save_model`` saves big models: ``out`` +
    ``out.name + '.data'`` with every initializer of >= 1 KiB at a 4096-aligned offset."""
    import onnx

    from export.external_data import save_model

    save_model(onnx.load(str(src)), out, external=True)
    return out


def round_robin(sessions: dict[str, object], feed: dict, iters: int) -> dict[str, dict]:
    """Per session ``{"wall": [...], "cpu": [...]}`` ms of ``iters`` forwards, one of each
    in turn, start rotated (``cpu``: this process's CPU time, all threads)."""
    names = list(sessions)
    out: dict[str, dict] = {n: {"wall": [], "cpu": []} for n in names}
    for i in range(iters):
        k = i % len(names)
        for n in names[k:] + names[:k]:
            t0, c0 = time.perf_counter(), time.process_time()
            sessions[n].run(None, feed)
            out[n]["wall"].append((time.perf_counter() - t0) * 1e3)
            out[n]["cpu"].append((time.process_time() - c0) * 1e3)
    return out


def _latency(args: argparse.Namespace, models: dict[str, dict[str, Path]]) -> dict:
    """(setting, precision) -> ``{"wall", "cpu"}`` ms samples: per precision, one session
    per setting in this process (no spinning, as edge-run's), timed round-robin
    (``--iters`` rounds after one warm-up forward each)."""
    from edge.runtime import create_session

    out = {}
    for prec, paths in models.items():
        sessions = {}
        for s, path in paths.items():
            if _memory(SETTINGS[s]).env_arena:
                continue    # process-wide: it would change the other sessions too
            sessions[s] = create_session(path, threads=args.threads, spinning=False,
                                         memory=_memory(SETTINGS[s]))
        feed = _feed(next(iter(paths.values())))
        for sess in sessions.values():
            sess.run(None, feed)
        for s, times in round_robin(sessions, feed, args.iters).items():
            out[(s, prec)] = times
        del sessions
    return out


def _run_child(args: argparse.Namespace, model: Path, setting: dict) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(model),
           "--setting", json.dumps(setting), "--threads", str(args.threads),
           "--warmup", str(args.warmup)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": tail}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _fmt(value: float | None, spec: str = ".0f") -> str:
    return "-" if value is None else format(value, spec)


def _mb(value: float | None) -> str:
    return "-" if value is None else f"{value / 2**20:.0f}"


def bench(args: argparse.Namespace, work: Path) -> list[dict]:
    """Rows per (setting, precision): memory from fresh processes, latency round-robin."""
    given = {k: Path(v) for k, v in (("fp32", args.fp32), ("int8", args.int8)) if v}
    external = {k: external_copy(p, work / f"{k}.ext.onnx") for k, p in given.items()
                if any(SETTINGS[s].get("external") for s in args.settings)}
    models = {prec: {s: external[prec] if SETTINGS[s].get("external") else path
                     for s in args.settings} for prec, path in given.items()}
    pairs = [(s, k) for s in args.settings for k in given]
    runs: dict[tuple[str, str], list[dict]] = {p: [] for p in pairs}
    for r in range(args.rounds):
        k = r % len(pairs)
        for s, prec in pairs[k:] + pairs[:k]:
            res = _run_child(args, models[prec][s], SETTINGS[s])
            runs[(s, prec)].append(res)
            print(f"round {r + 1} {s} {prec}: "
                  f"{res.get('error') or _mb(res['peak_bytes']) + ' MiB'}", file=sys.stderr)
    latency = _latency(args, models) if args.iters else {}
    rows = []
    for (s, prec), results in runs.items():
        ok = [x for x in results if "error" not in x]
        lat = latency.get((s, prec), {}).get("wall", [])
        cpu = latency.get((s, prec), {}).get("cpu", [])
        base = latency.get((args.settings[0], prec), {}).get("wall", [])
        rows.append({"setting": s, "precision": prec, "weights_bytes": weight_bytes(given[prec]),
                     "error": next((x["error"] for x in results if "error" in x), None),
                     "peak_bytes": max((x["peak_bytes"] for x in ok), default=None),
                     "load_peak_bytes": max((x["load_peak_bytes"] for x in ok), default=None),
                     "steady_bytes": max((x["steady_bytes"] for x in ok), default=None),
                     "load_s": min((x["load_s"] for x in ok), default=None),
                     "median_ms": statistics.median(lat) if lat else None,
                     "min_ms": min(lat) if lat else None, "latency_ms": lat,
                     "cpu_median_ms": statistics.median(cpu) if cpu else None,
                     "ratio": statistics.median(a / b for a, b in zip(lat, base))
                     if lat and base else None,
                     "memory": ok[0]["memory"] if ok else None})
    return rows


def edge_run_peak(model: Path, frames: int, threads: int, work: Path) -> dict:
    """Whole-process peak RSS of ``edge-run --demo`` with ``model`` (``ru_maxrss`` of that
    child from ``wait4``: the kernel's high-water mark of the process, everything in it)."""
    cmd = [sys.executable, "-m", "edge.cli.run", "--demo", "--frames", str(frames),
           "--model", str(model), "--threads", str(threads), "--out", str(work / "run")]
    t0 = time.perf_counter()
    with open(work / "stdout", "wb") as out, open(work / "stderr", "wb") as err_file:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err_file)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    seconds = time.perf_counter() - t0
    peak = usage.ru_maxrss * 1024
    tail = (work / "stderr").read_text(errors="replace").strip().splitlines() or ["?"]
    err = None if proc.returncode == 0 else tail[-1]
    return {"model": str(model), "frames": frames, "peak_bytes": peak, "seconds": seconds,
            "error": err}


def _print_table(args: argparse.Namespace, rows: list[dict]) -> None:
    print(f"\nmemory: a fresh process per setting and precision ({args.rounds} pass(es), the "
          f"largest reading), load + {args.warmup} forwards, above the process before the "
          f"load; MB = MiB. latency: {args.iters} round-robin forwards per setting in one "
          f"process per precision, no spinning; / first setting: median of per-round "
          f"ratios\n")
    print(f"| setting | precision | weights MB | peak MB | load peak MB | steady MB | "
          f"median ms | min ms | CPU ms | / {args.settings[0]} | load s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['setting']} | {r['precision']} | {_mb(r['weights_bytes'])} | "
              f"{_mb(r['peak_bytes'])} | {_mb(r['load_peak_bytes'])} | "
              f"{_mb(r['steady_bytes'])} | {_fmt(r['median_ms'])} | {_fmt(r['min_ms'])} | "
              f"{_fmt(r['cpu_median_ms'])} | {_fmt(r['ratio'], '.3f')} | "
              f"{_fmt(r['load_s'], '.1f')} |" + (f" error: {r['error']}" if r["error"] else ""))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fp32", help="FP32 model (edge-export ... --set depth=50)")
    p.add_argument("--int8", help="INT8 model (edge-calibrate int8)")
    p.add_argument("--settings", default=",".join(SETTINGS),
                   help=f"comma list of {', '.join(SETTINGS)}")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--warmup", type=int, default=3, help="forwards inside the memory probe")
    p.add_argument("--iters", type=int, default=5,
                   help="round-robin latency rounds (one process per precision; 0: none)")
    p.add_argument("--rounds", type=int, default=1,
                   help="fresh-process memory passes over every setting (0: none)")
    p.add_argument("--edge-run", nargs="*", metavar="ONNX", default=[],
                   help="also the whole-process peak of edge-run --demo with these models "
                        "(each in its own process)")
    p.add_argument("--frames", type=int, default=4, help="edge-run demo frames")
    p.add_argument("--json", help="also write the rows to this JSON file")
    p.add_argument("--child", help=argparse.SUPPRESS)
    p.add_argument("--setting", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, json.loads(args.setting), args.threads,
                                args.warmup)))
        return 0
    args.settings = [s for s in args.settings.split(",") if s]
    unknown = [s for s in args.settings if s not in SETTINGS]
    if unknown or not (args.fp32 or args.int8 or args.edge_run):
        p.error(f"unknown setting(s) {unknown}; choose from {list(SETTINGS)}" if unknown
                else "give --fp32 and/or --int8")

    import onnxruntime

    from edge.profile.environment import cpu_isa, cpu_model

    print(f"# peak RSS per session setting, ONNX Runtime {onnxruntime.__version__} CPU, "
          f"{cpu_model()} ({platform.machine()}, {', '.join(cpu_isa())}), "
          f"{os.cpu_count()} cores, {args.threads} threads, load average "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_memory.") as tmp:
        rows = bench(args, Path(tmp)) if args.fp32 or args.int8 else []
        runs = []
        for i, model in enumerate(args.edge_run):
            (Path(tmp) / str(i)).mkdir()
            runs.append(edge_run_peak(Path(model), args.frames, args.threads, Path(tmp) / str(i)))
    for r in runs:
        print(f"\nedge-run --demo --frames {r['frames']} --model {r['model']} --threads "
              f"{args.threads}: whole-process peak RSS {_mb(r['peak_bytes'])} MiB "
              f"({r['seconds']:.0f} s)" + (f" error: {r['error']}" if r["error"] else ""))
    if rows:
        _print_table(args, rows)
    print(f"\nload average after: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "edge_run": runs}, indent=2)
                                   + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
