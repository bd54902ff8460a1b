"""Property-based fuzzing of every decoder: at least 10 000 hypothesis cases each.

The decoders are those of every wire and file format: tube, environment, state, command,
status, disturbance, the demonstration CSV reader and the LASA ``.mat`` reader. The campaign
is the fuzz suite's own (``tests/fuzz``: ``fuzz_campaign.py`` and one ``fuzz_<decoder>.py``
per decoder), run in a subprocess as ``pytest tests/fuzz/test_fuzz_campaign.py --fuzz-cases N
--fuzz-report FILE``; this benchmark reads the report it writes and prints it. Its cases are
valid documents from generators (which must be accepted and decoded exactly) and their
mutations (truncated, oversize, wrong types at every JSON path, NaN and infinities, huge
integers, wrong shapes, non-SPD covariances, times going backwards, unknown schema versions,
nesting 10^5 levels deep, random bytes, invalid UTF-8, corrupted real LASA files). The quota
of a decoder is split evenly over its mutations.

Every case is judged by the suite's ``run_case``: accepted (valid and decoded exactly),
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
the same hypothesis version and source (hypothesis also draws constants from the project's
modules). ``main`` raises after writing its table and JSON when there is
any finding, so ``python -m benchmarks`` reports the run as failed until every decoder holds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.common import PROJECT_ROOT, print_table, write_json

CASES_PER_DECODER = 10_000
"""Cases per decoder of a full run."""

CAMPAIGN = PROJECT_ROOT / "tests" / "fuzz" / "test_fuzz_campaign.py"
"""The test that runs a campaign and writes its report."""

OUTPUT_TAIL = 4000
"""Characters of the campaign's output shown when it wrote no report."""


class FuzzFindings(RuntimeError):
    """The fuzzing found inputs that a decoder does not handle as its contract says."""


class CampaignFailed(RuntimeError):
    """The campaign's subprocess ended without writing its report."""


def campaign_command(
    cases: int, report: Path, names: Sequence[str] | None = None, base_seed: int | None = None
) -> list[str]:
    """The command line of a campaign: this interpreter's pytest on the campaign test.

    Args:
        cases: cases per decoder.
        report: the JSON file the campaign writes its report to.
        names: decoders to fuzz; None or empty for all.
        base_seed: the campaign's seed; None for the suite's (``fuzz_campaign.SEED``).
    """
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(CAMPAIGN)]
    command += ["--fuzz-cases", str(cases), "--fuzz-report", str(report)]
    if base_seed is not None:
        command += ["--fuzz-seed", str(base_seed)]
    if names:
        command += ["--fuzz-decoders", ",".join(names)]
    return command


def run(
    cases: int, names: Sequence[str] | None = None, base_seed: int | None = None
) -> dict[str, Any]:
    """Fuzz the named decoders (default all) in a subprocess; its report, without printing.

    Raises:
        CampaignFailed: the campaign wrote no report (an unknown decoder, a crash); the
            message ends with its output.
    """
    with tempfile.TemporaryDirectory(prefix="bench_fuzz_") as tmp:
        report = Path(tmp) / "report.json"
        done = subprocess.run(
            campaign_command(cases, report, names, base_seed),
            cwd=PROJECT_ROOT,
            capture_output=True,
            text=True,
            check=False,
        )
        if not report.exists():
            output = (done.stdout + done.stderr)[-OUTPUT_TAIL:]
            raise CampaignFailed(
                f"the fuzz campaign exited with status {done.returncode} and wrote no report:\n"
                f"{output}"
            )
        result: dict[str, Any] = json.loads(report.read_text(encoding="utf-8"))
    return result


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
