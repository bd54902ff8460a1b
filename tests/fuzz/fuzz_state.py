"""Fuzzing of the robot state decoder, :func:`pft.codec.decode_state` (``pft.state/1``).

Valid payloads are states of any sizes up to 48, in any buffer type, decoded with or without
the robot's sizes; the mutations are those of the binary layout (:mod:`fuzz_codec`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fuzz_codec import (
    CONTAINERS,
    binary_mutations,
    codec_names_where,
    decode_binary,
    same_bits,
    same_stamp,
)
from fuzz_engine import Case, Decoder, Doc
from fuzz_values import finite, float_arrays
from hypothesis import strategies as st

from executor.state import RobotState
from pft import codec
from pft.errors import PftError


@st.composite
def state_docs(draw: st.DrawFn) -> Doc:
    """A valid state payload (any sizes up to 48), with or without the robot's sizes."""
    nq, nv = draw(st.integers(0, 48)), draw(st.integers(0, 48))
    state = RobotState(
        stamp=draw(finite),
        q=draw(float_arrays((nq,))),
        v=draw(float_arrays((nv,))),
    )
    kwargs: dict[str, Any] = {"container": draw(st.sampled_from(CONTAINERS))}
    if draw(st.booleans()):
        kwargs.update(nq=nq, nv=nv)
    return Doc({"nq": nq, "nv": nv}, codec.encode_state(state), state, kwargs)


def same_state(result: object, case: Case) -> bool:
    """The state decoded holds the generated stamp and arrays bit for bit."""
    e = case.expected
    return (
        isinstance(result, RobotState)
        and same_stamp(result.stamp, e.stamp)
        and same_bits(result.q, e.q)
        and same_bits(result.v, e.v)
    )


def state_decoder() -> Decoder:
    """:func:`pft.codec.decode_state` under fuzzing."""

    def decode(case: Case, workdir: Path) -> object:
        return decode_binary(codec.decode_state, case)

    return Decoder(
        name="state",
        function="pft.codec.decode_state",
        error=codec.CodecError,
        root=PftError,
        decode=decode,
        names_where=codec_names_where("state"),
        same=same_state,
        mutations=binary_mutations(state_docs(), codec.STATE_MAGIC, command=False),
    )
