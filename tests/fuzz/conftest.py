"""Options and fixtures of the fuzz tests.

``--fuzz-cases N`` turns ``test_fuzz_campaign.py`` into a full campaign of at least N cases
per decoder (no time limit); ``--fuzz-decoders``, ``--fuzz-seed`` and ``--fuzz-report``
choose its decoders, its seed and the JSON file its report is written to
(:func:`fuzz_campaign.run`). Without them the campaign is a small one, and the rest of the
fuzz tests are unchanged by them. pytest reads these options only when this folder is named
on its command line (``pytest tests/fuzz ...``).
"""

from pathlib import Path

import pytest
from fuzz_campaign import SEED


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("fuzz", "fuzzing campaign (tests/fuzz/test_fuzz_campaign.py)")
    group.addoption(
        "--fuzz-cases",
        type=int,
        default=None,
        metavar="N",
        help="run a campaign of at least N cases per decoder (default: a small one)",
    )
    group.addoption(
        "--fuzz-decoders",
        default="",
        metavar="NAMES",
        help="comma-separated decoders of the campaign (default: all)",
    )
    group.addoption(
        "--fuzz-seed", type=int, default=SEED, metavar="SEED", help=f"campaign seed ({SEED})"
    )
    group.addoption(
        "--fuzz-report",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the campaign's report to FILE (JSON), findings or not",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """A campaign asked for with ``--fuzz-cases`` runs as long as its cases take."""
    if config.getoption("--fuzz-cases", default=None) is None:
        return
    for item in items:
        if item.get_closest_marker("fuzz_campaign") is not None:
            item.add_marker(pytest.mark.timeout(0))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "fuzz_campaign: the test that runs a fuzzing campaign")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder for the files the file readers under fuzzing read."""
    return tmp_path_factory.mktemp("fuzz")
