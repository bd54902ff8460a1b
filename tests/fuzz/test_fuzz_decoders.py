"""Property-based fuzzing of every decoder: the test-suite share.

Each (decoder, mutation) pair runs EXAMPLES cases of its strategy (``fuzz_<decoder>.py``,
collected by ``fuzz_strategies.decoders``; about 200-300 per decoder, deterministic:
``derandomize=True``); ``test_fuzz_campaign.py`` runs the same strategies with as many cases
as asked (``benchmarks/bench_fuzz.py``: at least 10 000 per decoder). A case passes when the
decoder accepts a valid document and gives back exactly what was generated, or rejects with
its documented error (a subclass of the package root) whose message names the source or the
field; anything else (another exception, a numpy RuntimeWarning, a wrong value, an invalid
document accepted) fails with the input and the traceback.

The engine is tested by hand in ``test_fuzz_engine.py``; inputs the fuzzing found are pinned
in ``test_fuzz_pinned.py``.
"""

import json
from pathlib import Path

import pytest
from fuzz_engine import Case, run_case
from fuzz_environment import environment_oversize_payload
from fuzz_lasa import LASA_DIR, lasa_seed_files
from fuzz_strategies import decoders
from fuzz_tube import tube_oversize_payload
from hypothesis import HealthCheck, Phase, given, settings

from learner.io.environment_file import DEFAULT_MAX_BYTES as ENVIRONMENT_CAP
from learner.io.tube_file import DEFAULT_MAX_BYTES as TUBE_CAP
from learner.io.tube_file import tube_from_json
from learner.tube import Tube

EXAMPLES = 20
"""Cases per (decoder, mutation) pair in the test suite."""

DECODERS = decoders()
PAIRS = [(d.name, m) for d in DECODERS.values() for m in d.mutations]

FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize=True,
    # No shrinking: a failure reports the case as generated (the pinned tests hold the
    # minimal inputs), which keeps a failing run as fast as a passing one.
    phases=[Phase.explicit, Phase.generate],
    database=None,
    deadline=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.filter_too_much,
        HealthCheck.large_base_example,
    ],
)


@pytest.mark.parametrize(("decoder", "mutation"), PAIRS, ids=[f"{d}-{m}" for d, m in PAIRS])
def test_decoder_accepts_or_rejects_clearly(decoder: str, mutation: str, workdir: Path) -> None:
    spec = DECODERS[decoder]

    @FUZZ
    @given(spec.mutations[mutation])
    def check(case: Case) -> None:
        outcome = run_case(spec, case, workdir)
        assert outcome.ok, outcome.describe(case)

    check()


def test_every_decoder_is_fuzzed_with_its_mutations() -> None:
    assert list(DECODERS) == [
        "tube",
        "environment",
        "state",
        "command",
        "status",
        "disturbance",
        "demonstration_csv",
        "lasa",
    ]
    for spec in DECODERS.values():
        assert issubclass(spec.error, spec.root)
        assert "valid" in spec.mutations and "truncated" in spec.mutations
    for name in ("tube", "environment", "status", "disturbance"):
        assert {"wrong_type", "non_finite", "deep_nesting", "invalid_utf8", "random_bytes"} <= set(
            DECODERS[name].mutations
        )
    assert {"non_spd", "time_backwards", "unknown_schema", "oversize", "wrong_shape"} <= set(
        DECODERS["tube"].mutations
    )
    assert {"times_backwards", "non_finite", "ragged"} <= set(
        DECODERS["demonstration_csv"].mutations
    )


def test_oversize_payloads_are_valid_documents_just_too_large() -> None:
    env = environment_oversize_payload()
    assert len(env) == ENVIRONMENT_CAP + 1
    assert json.loads(env) == {"box": [2.0, 3.5], "bin": [7.1, 1.2]}
    padded = tube_oversize_payload()
    assert len(padded) == TUBE_CAP + 1
    assert padded.startswith(b'{\n  "schema": "pft.tube/1"') and padded.rstrip().endswith(b"}")
    body = padded.replace(b" " * 1000, b"")
    assert isinstance(tube_from_json(body, "trimmed"), Tube)  # valid once the padding is gone


def test_lasa_mutations_start_from_the_bundled_dataset() -> None:
    names = [name for name, _ in lasa_seed_files()]
    assert "GShape.mat" in names, f"the LASA dataset is expected at {LASA_DIR}"
