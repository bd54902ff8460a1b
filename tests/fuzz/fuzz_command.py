"""Fuzzing of the command decoder, :func:`pft.codec.decode_command` (``pft.command/2``).

Valid payloads are commands of up to 48 joints, numbered (any ``seq`` and ``epoch`` >= 1) or
not (both 0), in any buffer type, decoded with or without the robot's joint count; the
mutations are those of the binary layout (:mod:`fuzz_codec`), plus a gripper byte other than
0 or 1 and a sequence number without an epoch (or the reverse).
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

from executor.state import Command
from pft import codec
from pft.errors import PftError


@st.composite
def command_docs(draw: st.DrawFn) -> Doc:
    """A valid command payload (up to 48 joints), with or without the robot's joint count."""
    n = draw(st.integers(0, 48))
    numbered = draw(st.booleans())
    command = Command(
        stamp=draw(finite),
        q_target=draw(float_arrays((n,))),
        v_target=draw(float_arrays((n,))),
        gripper_closed=draw(st.booleans()),
        seq=draw(st.integers(1, 2**64 - 1)) if numbered else 0,
        epoch=draw(st.integers(1, 2**32 - 1)) if numbered else 0,
    )
    kwargs: dict[str, Any] = {"container": draw(st.sampled_from(CONTAINERS))}
    if draw(st.booleans()):
        kwargs["n_joints"] = n
    return Doc({"nq": n, "nv": n}, codec.encode_command(command), command, kwargs)


def same_command(result: object, case: Case) -> bool:
    """The command decoded holds the generated stamp, targets and gripper bit for bit."""
    e = case.expected
    return (
        isinstance(result, Command)
        and same_stamp(result.stamp, e.stamp)
        and same_bits(result.q_target, e.q_target)
        and same_bits(result.v_target, e.v_target)
        and result.gripper_closed == e.gripper_closed
        and (result.seq, result.epoch) == (e.seq, e.epoch)
    )


def command_decoder() -> Decoder:
    """:func:`pft.codec.decode_command` under fuzzing."""

    def decode(case: Case, workdir: Path) -> object:
        return decode_binary(codec.decode_command, case)

    return Decoder(
        name="command",
        function="pft.codec.decode_command",
        error=codec.CodecError,
        root=PftError,
        decode=decode,
        names_where=codec_names_where("command"),
        same=same_command,
        mutations=binary_mutations(command_docs(), codec.COMMAND_MAGIC, command=True),
    )
