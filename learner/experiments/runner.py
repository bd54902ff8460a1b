"""How an experiment runs its independent cases and writes its results.

:func:`run_tasks` runs one function per case, in this process or spread over a process pool,
and returns the results in case order: each process first calls the experiment's initializer,
which puts what the cases share (its recognisers, the data) into :data:`WORKER_STATE`.
Results do not depend on the number of workers. Progress is shown with tqdm on stderr.
:func:`write_json` writes an experiment's JSON result atomically.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from tqdm import tqdm

from learner.errors import ExperimentError
from learner.io.atomic import atomic_write

__all__ = ["WORKER_STATE", "run_tasks", "write_json"]

WORKER_STATE: dict[str, Any] = {}
"""What the cases of the running experiment share in this process (set by its initializer)."""


def run_tasks(
    tasks: Sequence[tuple[Any, ...]],
    fn: Callable[..., Any],
    initializer: Callable[..., None],
    initargs: tuple[Any, ...],
    workers: int,
    progress: bool,
    desc: str,
) -> list[Any]:
    """Run ``fn(*task)`` for every task, in-process or over a process pool, in task order.

    Args:
        tasks: the arguments of every case.
        fn: the case function (a module-level function, so that it pickles).
        initializer: called with ``initargs`` once per process before its first case.
        initargs: the initializer's arguments.
        workers: processes (1: this process), >= 1.
        progress: show a progress bar on stderr.
        desc: the progress bar's label.

    Returns:
        ``fn``'s results, in the order of ``tasks``.

    Raises:
        ExperimentError: ``workers < 1``.
    """
    if workers < 1:
        raise ExperimentError(f"workers must be >= 1, got {workers}")
    bar = tqdm(total=len(tasks), desc=desc, file=sys.stderr, disable=not progress, leave=False)
    try:
        if workers == 1 or len(tasks) <= 1:
            initializer(*initargs)
            out = []
            for t in tasks:
                out.append(fn(*t))
                bar.update(1)
            return out
        with ProcessPoolExecutor(
            max_workers=min(workers, len(tasks)), initializer=initializer, initargs=initargs
        ) as pool:
            futures = [pool.submit(fn, *t) for t in tasks]
            for f in futures:
                f.add_done_callback(lambda _f: bar.update(1))
            return [f.result() for f in futures]
    finally:
        bar.close()
        WORKER_STATE.clear()


def write_json(path: Path, obj: dict[str, Any]) -> None:
    """Write an experiment's result as indented JSON (atomically; NaN and infinity refused)."""
    atomic_write(path, (json.dumps(obj, indent=2, allow_nan=False) + "\n").encode("utf-8"))
