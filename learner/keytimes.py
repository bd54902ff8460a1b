"""Key times of demonstrations: Algorithm 2, lines 1-5, of Dong & Williams (ICRA 2011).

The key times of a demonstration are its first sample, every sample ``n`` where the contact
flag changes (``contact[n] != contact[n - 1]``) and its last sample. The paper writes them
1-based (``{1, length(S_d)}`` plus the changes); this module returns 0-based sample indices,
so the paper's example (changes at steps 2 and 8 of 20, and at 3 and 12 of 25) gives
``[[0, 1, 7, 19], [0, 2, 11, 24]]``.

``keyTimes(d)`` is a *set* in the paper, so a contact change at the last sample does not add a
second key there: the key times are sorted and unique. A one-sample demonstration has the
single key time 0.

Key times are compared across demonstrations by their column index ``i`` (the i-th key time of
every demonstration), so every demonstration of one set must have the same number of them;
:func:`key_time_table` raises :class:`~learner.errors.KeyTimeMismatch` otherwise, naming the
demonstrations of each count.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from learner.demonstration import Demonstration
from learner.errors import KeyTimeMismatch, MotionVariableError

__all__ = ["contact_at_keys", "key_time_table", "key_times"]


def key_times(demo: Demonstration) -> list[int]:
    """The 0-based key sample indices of one demonstration.

    Args:
        demo: a demonstration with n >= 1 samples.

    Returns:
        Sorted unique indices: 0, every n with ``contact[n] != contact[n - 1]``, and n - 1.

    Raises:
        MotionVariableError: the demonstration has no samples, or its contact flags do not
            have one entry per sample.
    """
    contact = np.asarray(demo.contact)
    n = demo.n_samples
    if n == 0:
        raise MotionVariableError(f"demonstration {demo.name!r} has no samples")
    if contact.shape != (n,):
        raise MotionVariableError(
            f"demonstration {demo.name!r}: contact has shape {contact.shape}, expected ({n},)"
        )
    changes = np.flatnonzero(contact[1:] != contact[:-1]) + 1
    return sorted({0, n - 1, *(int(c) for c in changes)})


def key_time_table(demos: Sequence[Demonstration]) -> NDArray[np.intp]:
    """The key times of a demonstration set, one row per demonstration.

    Args:
        demos: D >= 1 demonstrations of one motion.

    Returns:
        0-based sample indices, shape (D, K), row d = :func:`key_times` of ``demos[d]``.

    Raises:
        MotionVariableError: no demonstrations.
        KeyTimeMismatch: the demonstrations have different numbers of key times; its
            ``counts`` maps every demonstration name to its count.
    """
    if len(demos) == 0:
        raise MotionVariableError("no demonstrations: key times need at least one")
    rows = [key_times(d) for d in demos]
    counts = {_unique_name(demos, k): len(r) for k, r in enumerate(rows)}
    if len(set(counts.values())) > 1:
        raise KeyTimeMismatch(counts)
    return np.asarray(rows, dtype=np.intp)


def contact_at_keys(demos: Sequence[Demonstration], table: NDArray[np.intp]) -> NDArray[np.int8]:
    """The contact flag at every key time, checked to agree across demonstrations.

    Args:
        demos: D demonstrations.
        table: their key times, shape (D, K), from :func:`key_time_table`.

    Returns:
        Contact at each key index, shape (K,), dtype int8 (the flag *from* that sample on).

    Raises:
        MotionVariableError: two demonstrations have the same number of key times but a
            different contact pattern (e.g. one starts in contact and the other does not);
            the message names one demonstration of each pattern.
    """
    patterns = np.stack(
        [np.asarray(d.contact, dtype=np.int8)[table[k]] for k, d in enumerate(demos)]
    )
    first = patterns[0]
    for k in range(1, len(demos)):
        if not np.array_equal(patterns[k], first):
            raise MotionVariableError(
                "demonstrations disagree on the contact pattern at their key times: "
                f"{demos[0].name!r} has {first.tolist()}, {demos[k].name!r} has "
                f"{patterns[k].tolist()}"
            )
    return first.copy()


def _unique_name(demos: Sequence[Demonstration], k: int) -> str:
    """A demonstration's name, made unique within the set by its index when needed."""
    name = demos[k].name or f"#{k}"
    if sum(1 for d in demos if d.name == demos[k].name) > 1:
        name = f"{name}#{k}"
    return name
