"""The registry of the fuzzed decoders: :func:`decoders`.

One module per decoder holds its valid-document generators and its mutations
(``fuzz_tube``, ``fuzz_environment``, ``fuzz_state``, ``fuzz_command``, ``fuzz_status``,
``fuzz_disturbance``, ``fuzz_demonstration``, ``fuzz_lasa``); :mod:`fuzz_engine` holds the
cases, the verdicts (:func:`fuzz_engine.run_case`) and the mutations every JSON decoder gets.
``test_fuzz_decoders.py`` runs a few hundred cases per decoder; ``fuzz_campaign.py`` runs as
many as asked (``pytest tests/fuzz/test_fuzz_campaign.py --fuzz-cases N``).
"""

from __future__ import annotations

from fuzz_command import command_decoder
from fuzz_demonstration import demonstration_decoder
from fuzz_disturbance import disturbance_decoder
from fuzz_engine import Decoder
from fuzz_environment import environment_decoder
from fuzz_lasa import lasa_decoder
from fuzz_state import state_decoder
from fuzz_status import status_decoder
from fuzz_tube import tube_decoder


def decoders() -> dict[str, Decoder]:
    """Every decoder under fuzzing, by name: the wire and file formats first, then the readers."""
    made = [
        tube_decoder(),
        environment_decoder(),
        state_decoder(),
        command_decoder(),
        status_decoder(),
        disturbance_decoder(),
        demonstration_decoder(),
        lasa_decoder(),
    ]
    return {d.name: d for d in made}
