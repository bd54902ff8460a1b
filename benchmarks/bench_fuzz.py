"""Property-based fuzzing of every decoder: at least 10 000 hypothesis cases each.

The decoders are those of issue 6 ("Bad input"): tube, environment, state, command, status,
disturbance, the demonstration CSV reader and the LASA ``.mat`` reader. The cases come from
``tests/fuzz/fuzz_strategies.py`` (shared with ``tests/fuzz/test_fuzz_decoders.py``, which runs a
few hundred per decoder): valid documents from generators (which must be accepted and decoded
exactly) and their mutations (truncated, oversize, wrong types at every JSON path, NaN and
infinities, huge integers, wrong shapes, non-SPD covariances, times going backwards, unknown
schema versions, nesting 10^5 levels deep, random bytes, invalid UTF-8, corrupted real LASA
files). The quota of a decoder is split evenly over its mutations.

Every case is judged by ``fuzz_strategies.run_case``: accepted (valid and decoded exactly),
rejected with a clear error (the documented error class, a message naming the source or the
field), or a finding: an uncaught exception (anything else, numpy RuntimeWarnings included),
an unclear message, a wrong verdict (an invalid document accepted, a valid one rejected or
decoded to something else). The first table has one row per decoder; the second lists the
findings, grouped by exception and the line that raised it, with one input each (the JSON
keeps up to three inputs and a traceback per group).

"longest msg" is the longest rejection message seen [characters]; "median ms" and "p99 ms" are
the wall time of one case (the decoder call, plus writing the file for the CSV and LASA
readers), measured in the same run.

Run: ``python -m benchmarks bench_fuzz`` (or ``python -m benchmarks.bench_fuzz --cases N
--decoders tube status`` for a quicker look). Generation is seeded, so a run is repeatable on
the same hypothesis version. ``main`` raises after writing its table and JSON when there is
any finding, so ``python -m benchmarks`` reports the run as failed until every decoder holds.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, Phase, given, seed, settings
from tests.fuzz_strategies import Case, Decoder, Outcome, decoders, run_case

from benchmarks.common import print_table, write_json

CASES_PER_DECODER = 10_000
SEED = 20_110_509
"""Base seed of the hypothesis runs (each mutation and retry adds to it)."""

EXAMPLES_KEPT = 3
"""Inputs kept per group of findings in the JSON."""

FINDING_VERDICTS = ("uncaught", "unclear", "wrongly_accepted", "wrongly_rejected", "wrong_value")


class FuzzFindings(RuntimeError):
    """The fuzzing found inputs that a decoder does not handle as its contract says."""


@dataclass
class Tally:
    """Counts and findings of one decoder (or one mutation)."""

    verdicts: Counter[str] = field(default_factory=Counter)
    seconds: list[float] = field(default_factory=list)
    longest_message: int = 0
    findings: dict[tuple[str, str, str], dict[str, Any]] = field(default_factory=dict)

    def add(self, mutation: str, case: Case, outcome: Outcome, seconds: float) -> None:
        """Count one case; keep its input when it is a finding."""
        self.verdicts[outcome.verdict] += 1
        self.seconds.append(seconds)
        if outcome.verdict == "rejected":
            self.longest_message = max(self.longest_message, len(outcome.message))
        if outcome.ok:
            return
        key = (outcome.verdict, outcome.exception, outcome.where)
        group = self.findings.setdefault(
            key,
            {
                "verdict": outcome.verdict,
                "exception": outcome.exception,
                "where": outcome.where,
                "count": 0,
                "mutations": Counter(),
                "examples": [],
            },
        )
        group["count"] += 1
        group["mutations"][mutation] += 1
        if len(group["examples"]) < EXAMPLES_KEPT:
            group["examples"].append(
                {
                    "mutation": mutation,
                    "note": case.note,
                    "kwargs": {k: repr(v) for k, v in case.kwargs.items()},
                    "payload": case.excerpt(400),
                    "message": outcome.message[:1000],
                    "trace": outcome.trace,
                }
            )


def fuzz_mutation(
    spec: Decoder, mutation: str, quota: int, workdir: Path, base_seed: int, tally: Tally
) -> int:
    """Run ``quota`` cases of one mutation (retrying with new seeds if hypothesis stops early).

    Returns:
        The number of cases run.
    """
    strategy = spec.mutations[mutation]
    done = 0
    for attempt in range(50):
        remaining = quota - done
        if remaining <= 0:
            break
        before = done

        @seed(base_seed + 1000 * attempt)
        @settings(
            max_examples=remaining,
            phases=[Phase.generate],
            database=None,
            deadline=None,
            suppress_health_check=list(HealthCheck),
        )
        @given(strategy)
        def one(case: Case) -> None:
            nonlocal done
            if done >= quota:
                return
            t0 = time.perf_counter()
            outcome = run_case(spec, case, workdir)
            tally.add(mutation, case, outcome, time.perf_counter() - t0)
            done += 1

        one()
        if done == before:  # the strategy's space is exhausted
            break
    return done


def fuzz_decoder(spec: Decoder, cases: int, workdir: Path, base_seed: int) -> dict[str, Any]:
    """Fuzz one decoder with at least ``cases`` cases; its row of the table, as a dict."""
    quota = math.ceil(cases / len(spec.mutations))
    total = Tally()
    per_mutation: dict[str, dict[str, int]] = {}
    t0 = time.perf_counter()
    for k, mutation in enumerate(spec.mutations):
        mine = Tally()
        fuzz_mutation(spec, mutation, quota, workdir, base_seed + k, mine)
        per_mutation[mutation] = dict(mine.verdicts)
        total.verdicts.update(mine.verdicts)
        total.seconds.extend(mine.seconds)
        total.longest_message = max(total.longest_message, mine.longest_message)
        for key, group in mine.findings.items():
            if key in total.findings:
                merged = total.findings[key]
                merged["count"] += group["count"]
                merged["mutations"].update(group["mutations"])
                room = EXAMPLES_KEPT - len(merged["examples"])
                merged["examples"].extend(group["examples"][:room])
            else:
                total.findings[key] = group
    elapsed = time.perf_counter() - t0
    seconds = np.array(total.seconds)
    v = total.verdicts
    return {
        "function": spec.function,
        "error": f"{spec.error.__module__}.{spec.error.__name__}",
        "cases": int(sum(v.values())),
        "accepted": v["accepted"],
        "rejected_clear": v["rejected"],
        "uncaught": v["uncaught"],
        "unclear": v["unclear"],
        "wrong_verdict": v["wrongly_accepted"] + v["wrongly_rejected"] + v["wrong_value"],
        "verdicts": dict(v),
        "mutations": per_mutation,
        "longest_rejection_message": total.longest_message,
        "case_median_ms": float(np.median(seconds) * 1e3) if seconds.size else 0.0,
        "case_p99_ms": float(np.percentile(seconds, 99) * 1e3) if seconds.size else 0.0,
        "elapsed_s": elapsed,
        "findings": [
            {**g, "mutations": dict(g["mutations"])}
            for g in sorted(total.findings.values(), key=lambda g: -g["count"])
        ],
    }


def run(cases: int, names: list[str] | None = None, base_seed: int = SEED) -> dict[str, Any]:
    """Fuzz the named decoders (default all); the benchmark's result without printing."""
    specs = decoders()
    chosen = names or list(specs)
    unknown = sorted(set(chosen) - set(specs))
    if unknown:
        raise ValueError(f"unknown decoder(s) {unknown}; available: {list(specs)}")
    rows: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench_fuzz_") as tmp:
        for k, name in enumerate(chosen):
            rows[name] = fuzz_decoder(specs[name], cases, Path(tmp), base_seed + 100 * k)
    return {
        "cases_per_decoder": cases,
        "seed": base_seed,
        "decoders": rows,
        "total_cases": sum(r["cases"] for r in rows.values()),
        "total_findings": sum(
            r["uncaught"] + r["unclear"] + r["wrong_verdict"] for r in rows.values()
        ),
    }


def report(result: dict[str, Any]) -> None:
    """Print the decoder table and the findings table."""
    rows = []
    for name, r in result["decoders"].items():
        rows.append(
            [
                name,
                r["function"],
                r["cases"],
                r["accepted"],
                r["rejected_clear"],
                r["uncaught"],
                r["unclear"],
                r["wrong_verdict"],
                r["longest_rejection_message"],
                round(r["case_median_ms"], 2),
                round(r["case_p99_ms"], 2),
            ]
        )
    print_table(
        f"Fuzzing every decoder ({result['cases_per_decoder']} cases each, seed {result['seed']})",
        [
            "decoder",
            "function",
            "cases",
            "accepted",
            "rejected (clear)",
            "uncaught",
            "unclear",
            "wrong verdict",
            "longest msg",
            "median ms",
            "p99 ms",
        ],
        rows,
    )
    findings = []
    for name, r in result["decoders"].items():
        for g in r["findings"]:
            example = g["examples"][0]
            mutations = ", ".join(f"{m} {n}" for m, n in sorted(g["mutations"].items()))
            findings.append(
                [
                    name,
                    g["verdict"],
                    g["exception"] or "-",
                    g["where"] or "-",
                    g["count"],
                    mutations[:60],
                    example["note"][:70],
                ]
            )
    if findings:
        print_table(
            "Findings (exception, where it was raised, cases, mutations, one input)",
            ["decoder", "verdict", "exception", "where", "cases", "mutations", "example"],
            findings,
        )
    else:
        print("\nNo findings: every case was accepted exactly or rejected with a clear error.")


def main(out_dir: Path, cases: int = CASES_PER_DECODER) -> dict[str, Any]:
    result = run(cases)
    report(result)
    write_json(out_dir, "bench_fuzz", result)
    if result["total_findings"]:
        raise FuzzFindings(
            f"{result['total_findings']} fuzz cases were not handled as the decoders' contracts "
            f"say; see the findings table and {out_dir / 'bench_fuzz.json'}"
        )
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_fuzz")
    parser.add_argument("--cases", type=int, default=CASES_PER_DECODER)
    parser.add_argument("--decoders", nargs="*", default=None)
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    args = parser.parse_args()
    outcome = run(args.cases, args.decoders)
    report(outcome)
    write_json(args.out, "bench_fuzz", outcome)
    raise SystemExit(1 if outcome["total_findings"] else 0)
