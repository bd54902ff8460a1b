"""A fuzzing campaign (:func:`fuzz_campaign.run`): small in the suite, as large as asked.

``pytest tests/fuzz/test_fuzz_campaign.py --fuzz-cases 10000 --fuzz-report FILE.json`` is
the campaign of ``benchmarks/bench_fuzz.py`` (options in ``conftest.py``). The report is
written before the verdict, so a campaign with findings still leaves them in FILE.json.
"""

import json
from pathlib import Path

import pytest
from fuzz_campaign import SEED, UnknownDecoder, run
from fuzz_strategies import decoders

SMALL_CAMPAIGN = 1
"""Cases per decoder of the campaign in the suite: one case of each mutation."""


@pytest.mark.fuzz_campaign
def test_campaign(request: pytest.FixtureRequest) -> None:
    option = request.config.getoption
    cases = option("--fuzz-cases", default=None) or SMALL_CAMPAIGN
    names = [n.strip() for n in str(option("--fuzz-decoders", default="")).split(",")]
    seed = option("--fuzz-seed", default=SEED)
    try:
        report = run(cases, [n for n in names if n], seed)
    except UnknownDecoder as exc:
        pytest.fail(str(exc), pytrace=False)
    path: Path | None = option("--fuzz-report", default=None)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    specs = decoders()
    for name, row in report["decoders"].items():
        assert row["cases"] >= len(specs[name].mutations), (name, row["mutations"])
        assert set(row["mutations"]) == set(specs[name].mutations)
    findings = [
        f"{name}: {g['count']} x {g['verdict']} {g['exception']} at {g['where']}: "
        f"{g['examples'][0]['note']} {g['examples'][0]['message'][:300]}"
        for name, row in report["decoders"].items()
        for g in row["findings"]
    ]
    assert report["total_findings"] == 0, "\n".join(findings)
