"""A fuzzing campaign: many seeded cases per decoder, every verdict counted, findings kept.

:func:`run` fuzzes the named decoders of :func:`fuzz_strategies.decoders` with at least
``cases`` cases each (the quota of a decoder is split evenly over its mutations) and returns
the report: one row per decoder (counts per verdict, per mutation, the longest rejection
message, the wall time of one case) and its findings, grouped by verdict, exception and the
line that raised it, with up to :data:`EXAMPLES_KEPT` inputs and a traceback each.

``tests/fuzz/test_fuzz_campaign.py`` runs it: a small campaign in the test suite, or as many
cases as asked (``--fuzz-cases N --fuzz-report FILE.json``, options of ``conftest.py``);
``benchmarks/bench_fuzz.py`` runs that test in a subprocess and prints the report.
Generation is seeded, so a campaign is repeatable on the same hypothesis version and the same
source (hypothesis also draws constants it finds in the project's modules).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fuzz_engine import Case, Decoder, Outcome, run_case
from fuzz_strategies import decoders
from hypothesis import HealthCheck, Phase, given, seed, settings

SEED = 20_110_509
"""Base seed of a campaign (each decoder, mutation and retry adds to it)."""

EXAMPLES_KEPT = 3
"""Inputs kept per group of findings."""


class UnknownDecoder(ValueError):
    """A campaign was asked for a decoder that is not fuzzed."""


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
    """Fuzz one decoder with at least ``cases`` cases; its row of the report."""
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


def run(cases: int, names: Sequence[str] | None = None, base_seed: int = SEED) -> dict[str, Any]:
    """Fuzz the named decoders (default all) with at least ``cases`` cases each.

    Args:
        cases: cases per decoder, at least one per mutation.
        names: decoder names (:func:`fuzz_strategies.decoders`); None or empty for all.
        base_seed: the campaign's seed.

    Returns:
        The report: ``cases_per_decoder``, ``seed``, ``decoders`` (name -> row),
        ``total_cases`` and ``total_findings``.

    Raises:
        UnknownDecoder: a name is not a fuzzed decoder.
    """
    specs = decoders()
    chosen = list(names or specs)
    unknown = sorted(set(chosen) - set(specs))
    if unknown:
        raise UnknownDecoder(f"unknown decoder(s) {unknown}; available: {list(specs)}")
    rows: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="fuzz_campaign_") as tmp:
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
