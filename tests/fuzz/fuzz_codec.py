"""What the fuzzing of :mod:`pft.codec`'s decoders shares (state, command, status).

The mutations of the binary ``pft.state/1`` and ``pft.command/1`` layouts (offsets as in
:mod:`pft.codec`), the buffer types a binary payload arrives in, and the rule that a
:class:`pft.codec.CodecError` names its payload and field.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from fuzz_engine import Case, Doc, from_docs, valid_case
from hypothesis import strategies as st

from pft import codec

NAN_PATTERNS = (
    0x7FF8000000000000,  # quiet NaN
    0xFFF8000000000000,  # negative quiet NaN
    0x7FF0000000000001,  # signalling NaN
    0x7FF8DEADBEEF0001,  # NaN with a payload
    0x7FF0000000000000,  # +inf
    0xFFF0000000000000,  # -inf
)
"""IEEE 754 bit patterns of the non-finite doubles put into binary payloads."""

CONTAINERS = ("bytes", "bytearray", "memoryview")
"""The buffer types a binary payload is decoded from."""


def as_container(payload: bytes, container: str) -> bytes | bytearray | memoryview:
    """``payload`` in the buffer type named ``container`` (one of :data:`CONTAINERS`)."""
    if container == "bytearray":
        return bytearray(payload)
    if container == "memoryview":
        return memoryview(payload)
    return payload


def decode_binary(decode: Callable[..., object], case: Case) -> object:
    """``decode`` run on the case's payload in its container, with its other keyword arguments."""
    kwargs = dict(case.kwargs)
    container = kwargs.pop("container", "bytes")
    return decode(as_container(case.payload, container), **kwargs)


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shapes and equal bytes (NaN payloads and signed zeros included)."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def same_stamp(a: float, b: float) -> bool:
    """Equal stamps, bit for bit."""
    return struct.pack("<d", a) == struct.pack("<d", b)


def codec_names_where(payload: str) -> Callable[[Exception, Case, Path], bool]:
    """A ``names_where`` check: a :class:`pft.codec.CodecError` of ``payload`` naming a field."""

    def check(exc: Exception, case: Case, workdir: Path) -> bool:
        return isinstance(exc, codec.CodecError) and exc.payload == payload and bool(exc.field)

    return check


def binary_mutations(
    docs: st.SearchStrategy[Doc], magic: bytes, command: bool
) -> dict[str, st.SearchStrategy[Case]]:
    """Mutations of a ``pft.state/1`` or ``pft.command/2`` payload (layout in pft.codec)."""
    version = codec.COMMAND_VERSION if command else codec.VERSION
    header = codec.COMMAND_HEADER_SIZE if command else codec.HEADER_SIZE

    def plain(doc: Doc) -> dict[str, Any]:
        return {k: v for k, v in doc.kwargs.items() if k != "container"}

    def truncated(draw: st.DrawFn, doc: Doc) -> Case:
        cut = draw(st.integers(0, len(doc.payload) - 1))
        return Case("truncated", doc.payload[:cut], "invalid", note=f"first {cut} bytes")

    def extended(draw: st.DrawFn, doc: Doc) -> Case:
        tail = draw(st.binary(min_size=1, max_size=64))
        return Case(
            "extended",
            doc.payload + tail,
            "invalid",
            note=f"{len(tail)} bytes appended",
            kwargs=plain(doc),
        )

    def unknown_schema(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        if draw(st.booleans()):
            other = draw(st.binary(min_size=4, max_size=4).filter(lambda m: m != magic))
            data[0:4] = other
            note = f"magic {other!r}"
        else:
            other_version = draw(st.integers(0, 0xFFFF).filter(lambda v: v != version))
            data[4:6] = struct.pack("<H", other_version)
            note = f"version {other_version}"
        return Case("unknown_schema", bytes(data), "invalid", note=note, kwargs=plain(doc))

    def bad_sizes(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        offset = 6 if command else draw(st.sampled_from([16, 18]))
        old = struct.unpack_from("<H", data, offset)[0]
        new = draw(st.integers(0, 0xFFFF).filter(lambda v: v != old))
        struct.pack_into("<H", data, offset, new)
        name = "n_joints" if command else ("nq" if offset == 16 else "nv")
        return Case("bad_sizes", bytes(data), "invalid", note=f"{name} {old} -> {new}")

    def non_finite(draw: st.DrawFn, doc: Doc) -> Case:
        count = doc.obj["nq"] + doc.obj["nv"]
        slot = draw(st.integers(-1, count - 1))
        offset = 8 if slot < 0 else header + 8 * slot
        bits = draw(st.sampled_from(NAN_PATTERNS))
        data = bytearray(doc.payload)
        struct.pack_into("<Q", data, offset, bits)
        what = "stamp" if slot < 0 else f"float slot {slot}"
        return Case("non_finite", bytes(data), "invalid", note=f"{what} := 0x{bits:016x}")

    def wrong_robot(draw: st.DrawFn, doc: Doc) -> Case:
        delta = draw(st.integers(1, 5)) * draw(st.sampled_from([-1, 1]))
        if command:
            kwargs = {"n_joints": max(0, doc.obj["nq"] + delta)}
            if kwargs["n_joints"] == doc.obj["nq"]:
                kwargs["n_joints"] += 1
        else:
            which = draw(st.sampled_from(["nq", "nv"]))
            kwargs = {which: doc.obj[which] + abs(delta)}
        return Case(
            "wrong_robot", doc.payload, "invalid", note=f"decoded with {kwargs}", kwargs=kwargs
        )

    def byte_flip(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        flips = draw(
            st.lists(
                st.tuples(st.integers(0, len(data) - 1), st.integers(1, 255)),
                min_size=1,
                max_size=8,
            )
        )
        for at, mask in flips:
            data[at] ^= mask
        return Case("byte_flip", bytes(data), "any", note=f"xor at {flips}", kwargs=plain(doc))

    def random_bytes(draw: st.DrawFn, doc: Doc) -> Case:
        data = draw(st.binary(max_size=1024))
        if draw(st.booleans()):
            data = magic + struct.pack("<H", version) + data
        return Case("random_bytes", data, "any", note="random bytes")

    def reserved(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        slots = [29, 30, 31] if command else [6, 7, 20, 21, 22, 23]
        at = draw(st.sampled_from(slots))
        data[at] = draw(st.integers(1, 255))
        return Case("reserved_bytes", bytes(data), "any", note=f"byte {at} = {data[at]}")

    out = {
        "valid": from_docs(docs, valid_case),
        "truncated": from_docs(docs, truncated),
        "extended": from_docs(docs, extended),
        "unknown_schema": from_docs(docs, unknown_schema),
        "bad_sizes": from_docs(docs, bad_sizes),
        "non_finite": from_docs(docs, non_finite),
        "wrong_robot": from_docs(docs, wrong_robot),
        "byte_flip": from_docs(docs, byte_flip),
        "random_bytes": from_docs(docs, random_bytes),
        "reserved_bytes": from_docs(docs, reserved),
    }
    if command:

        def gripper(draw: st.DrawFn, doc: Doc) -> Case:
            data = bytearray(doc.payload)
            data[28] = draw(st.integers(2, 255))
            return Case("bad_gripper", bytes(data), "invalid", note=f"gripper byte {data[28]}")

        def sequence(draw: st.DrawFn, doc: Doc) -> Case:
            # seq and epoch are both 0 (unnumbered) or both non-zero: break that, or set any
            # pair (valid when it keeps the rule)
            data = bytearray(doc.payload)
            seq, epoch = struct.unpack_from("<QI", data, 16)
            if draw(st.booleans()):
                if seq and epoch:
                    seq, epoch = draw(st.sampled_from([(0, epoch), (seq, 0)]))
                else:
                    lone_seq = (draw(st.integers(1, 2**64 - 1)), 0)
                    lone_epoch = (0, draw(st.integers(1, 2**32 - 1)))
                    seq, epoch = draw(st.sampled_from([lone_seq, lone_epoch]))
                expect = "invalid"
            else:
                seq, epoch = draw(st.integers(0, 2**64 - 1)), draw(st.integers(0, 2**32 - 1))
                expect = "any"
            struct.pack_into("<QI", data, 16, seq, epoch)
            return Case("sequence", bytes(data), expect, note=f"seq {seq}, epoch {epoch}")

        out["bad_gripper"] = from_docs(docs, gripper)
        out["sequence"] = from_docs(docs, sequence)
    return out
