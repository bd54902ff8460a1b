"""Fuzzing of the push decoder, :func:`pft.sim.disturbance.decode` (``pft.disturbance/1``).

Valid documents are pushes of the three kinds (joint impulse, tool force, chassis push), as
the encoder writes them or re-encoded. Besides the JSON mutations every decoder gets,
``bad_value`` breaks one member (an unknown type or key, a missing member, no joints, a
repeated joint, lengths that differ, a duration that is not positive, a vector of the wrong
length, a boolean for a number).
"""

from __future__ import annotations

import json
from typing import Any

from fuzz_engine import Case, Decoder, Doc, JsonRules, dumps, from_docs, json_mutations, merge
from fuzz_values import finite
from hypothesis import strategies as st

from pft.errors import PftError
from pft.sim import disturbance as dist

joint_names = st.text(min_size=1, max_size=10)


@st.composite
def disturbances(draw: st.DrawFn) -> dist.Disturbance:
    """A random valid push of any of the three kinds."""
    kind = draw(st.sampled_from(["joint_impulse", "tool_force", "chassis_push"]))
    duration = st.floats(0.0, 1e6, exclude_min=True)
    if kind == "joint_impulse":
        joints = draw(st.lists(joint_names, min_size=1, max_size=6, unique=True))
        dv = draw(st.lists(finite, min_size=len(joints), max_size=len(joints)))
        return dist.JointImpulse(joints=tuple(joints), delta_v=tuple(dv))
    three = st.tuples(finite, finite, finite)
    if kind == "tool_force":
        return dist.ToolForce(force=draw(three), duration=draw(duration))
    return dist.ChassisPush(linear=draw(three), angular=draw(three), duration=draw(duration))


@st.composite
def disturbance_docs(draw: st.DrawFn) -> Doc:
    """A valid push document (the encoder's bytes, or the same object re-encoded)."""
    push = draw(disturbances())
    obj = dist.to_dict(push)
    if draw(st.booleans()):
        payload = dist.encode(push)
    else:
        payload = json.dumps(obj, indent=draw(st.sampled_from([None, 2])), sort_keys=True).encode()
    return Doc(obj, payload, push)


def _disturbance_bad_value(draw: st.DrawFn, doc: Doc) -> Case:
    obj = doc.obj
    kind = obj["type"]
    choices = ["unknown_type", "unknown_key", "missing_key"]
    if kind == "joint_impulse":
        choices += ["no_joints", "duplicate_joint", "lengths_differ", "empty_name", "joints_string"]
    else:
        choices += ["duration_zero", "duration_negative", "vector_short", "vector_long", "boolean"]
    problem = draw(st.sampled_from(choices))
    new: dict[str, Any] = dict(obj)
    vector = "force" if kind == "tool_force" else "linear"
    if problem == "unknown_type":
        new["type"] = draw(st.sampled_from(["kick", "JOINT_IMPULSE", "", "tool-force"]))
    elif problem == "unknown_key":
        new[draw(st.sampled_from(["frame", "Duration", "t"]))] = 1.0
    elif problem == "missing_key":
        del new[draw(st.sampled_from(sorted(set(obj) - {"schema"})))]
    elif problem == "no_joints":
        new["joints"], new["delta_v"] = [], []
    elif problem == "duplicate_joint":
        new["joints"] = [obj["joints"][0], *obj["joints"]]
        new["delta_v"] = [0.0, *obj["delta_v"]]
    elif problem == "lengths_differ":
        new["delta_v"] = [*obj["delta_v"], 0.0]
    elif problem == "empty_name":
        new["joints"] = ["", *obj["joints"][1:]]
    elif problem == "joints_string":
        new["joints"] = "limb1_hp"
    elif problem == "duration_zero":
        new["duration"] = 0.0
    elif problem == "duration_negative":
        new["duration"] = -abs(obj["duration"])
    elif problem == "vector_short":
        new[vector] = obj[vector][:2]
    elif problem == "vector_long":
        new[vector] = [*obj[vector], 0.0]
    else:
        new[vector] = [True, *obj[vector][1:]]
    return Case("bad_value", dumps(new), "invalid", note=f"{kind}: {problem}")


def disturbance_decoder() -> Decoder:
    """:func:`pft.sim.disturbance.decode` under fuzzing."""
    docs = disturbance_docs()
    rules = JsonRules(
        schema_key="schema", schema_value=dist.SCHEMA, finite_only=True, duplicates_rejected=False
    )
    mutations = merge(
        json_mutations(docs, rules), {"bad_value": from_docs(docs, _disturbance_bad_value)}
    )
    return Decoder(
        name="disturbance",
        function="pft.sim.disturbance.decode",
        error=dist.DisturbanceError,
        root=PftError,
        decode=lambda case, workdir: dist.decode(case.payload),
        names_where=lambda exc, case, workdir: str(exc).startswith("disturbance"),
        same=lambda result, case: result == case.expected,
        mutations=mutations,
    )
