"""Shared helpers of the benchmarks: timing, one printed table per benchmark, JSON output.

Benchmarks print figures; tests never time anything. Every benchmark module exposes
``main(out_dir: Path) -> dict`` and is run by ``python -m benchmarks`` (``make bench``).
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

PROJECT_ROOT = Path(__file__).resolve().parents[1]
"""The project's folder (benchmarks run from it)."""


def time_calls(fn: Callable[[], object], repeat: int, warmup: int = 3) -> np.ndarray:
    """Call ``fn`` ``warmup`` times untimed, then ``repeat`` times; return seconds per call."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeat)
    for k in range(repeat):
        t0 = time.perf_counter()
        fn()
        out[k] = time.perf_counter() - t0
    return out


def summary_ms(samples_s: np.ndarray) -> dict[str, float]:
    """Median, p99 and max of a sample of durations, in milliseconds."""
    return {
        "median_ms": float(np.median(samples_s) * 1e3),
        "p99_ms": float(np.percentile(samples_s, 99) * 1e3),
        "max_ms": float(np.max(samples_s) * 1e3),
        "n": int(samples_s.size),
    }


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "system": platform.platform(),
    }


def print_table(title: str, header: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    """Print one aligned table with a title line."""
    cells = [[str(h) for h in header]] + [
        [f"{c:.3f}" if isinstance(c, float) else str(c) for c in row] for row in rows
    ]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    print(f"\n== {title}")
    for k, row in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
        if k == 0:
            print("  ".join("-" * w for w in widths))


def write_json(out_dir: Path, name: str, result: dict[str, Any]) -> Path:
    """Write ``result`` (plus the machine description) to ``out_dir/name.json``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.json"
    payload = {"benchmark": name, "machine": machine(), **result}
    path.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    return path


def run_timed(name: str, main: Callable[[Path, float | None], object], default: str) -> None:
    """The command line of a benchmark that runs for a time: ``--seconds`` and ``--out``.

    Args:
        name: the module's stem (``bench_flood``).
        main: its ``main(out_dir, seconds)``.
        default: what ``--seconds`` is when not given, for the help.
    """
    import argparse

    parser = argparse.ArgumentParser(prog=f"python -m benchmarks.{name}")
    parser.add_argument("--seconds", type=float, default=None, help=f"duration ({default})")
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    args = parser.parse_args()
    main(args.out, args.seconds)
