"""Run every ``benchmarks/bench_*.py`` (or those named on the command line).

Usage: ``python -m benchmarks [NAME ...] [--out DIR]``; NAME is a module stem such as
``bench_dtw``. Each module's ``main(out_dir)`` prints its table and writes its JSON.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path


def main() -> int:
    """Run the selected benchmarks; exit status 1 when any raised."""
    here = Path(__file__).parent
    names = sorted(p.stem for p in here.glob("bench_*.py"))
    parser = argparse.ArgumentParser(prog="python -m benchmarks")
    parser.add_argument("names", nargs="*", help=f"benchmarks to run (default all): {names}")
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    args = parser.parse_args()
    unknown = sorted(set(args.names) - set(names))
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; available: {names}")
    failed = 0
    for name in args.names or names:
        module = importlib.import_module(f"benchmarks.{name}")
        try:
            module.main(args.out)
        except Exception as exc:  # a broken benchmark must not hide the others' figures
            print(f"{name}: FAILED: {exc!r}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
