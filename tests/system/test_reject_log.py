"""Rejected payloads reach the log rate-limited per key (:class:`pft.bus.RejectionLog`).

1. The rule, on a real logger with times given by hand: the first rejection on a key in full,
   then at most one summary per key per second that counts the rest, a quiet second starts
   afresh, keys are independent.
2. The executor daemon (``pft executor``, its own process) under a garbage burst on Zenoh
   (1,000 malformed states a second for 1.5 s, and malformed tubes): a handful of log lines
   instead of one per payload, and the lines still account for every rejection the status
   counts.
"""

import logging
import math
import re
import time

import faultnet as fn
import numpy as np
import pytest
import zenoh

from pft import bus

LOGGER = "pft.test.rejections"


def _lines(caplog: pytest.LogCaptureFixture) -> list[tuple[int, str]]:
    lines = [(r.levelno, r.getMessage()) for r in caplog.records if r.name == LOGGER]
    caplog.clear()
    return lines


def test_first_in_full_then_one_summary_per_key_per_second(caplog):
    caplog.set_level(logging.DEBUG, logger=LOGGER)
    rejections = bus.RejectionLog(logging.getLogger(LOGGER), period=1.0)
    rejections.rejected("pft/a/state", "bad 0", now=10.0)
    assert _lines(caplog) == [(logging.WARNING, "pft/a/state: bad 0")]
    for k in range(1, 10):  # 9 more within the second: nothing logged yet
        rejections.rejected("pft/a/state", f"bad {k}", now=10.0 + 0.1 * k)
    rejections.flush(now=10.95)
    assert _lines(caplog) == []
    rejections.rejected("pft/a/tube", "no JSON", logging.ERROR, now=10.96)  # another key
    assert _lines(caplog) == [(logging.ERROR, "pft/a/tube: no JSON")]
    rejections.flush(now=11.0)
    assert _lines(caplog) == [
        (logging.WARNING, "9 more rejected on pft/a/state in the last 1.0 s; last: bad 9")
    ]
    # one more in the next second, summarised when that second is over
    rejections.rejected("pft/a/state", "bad 10", now=11.5)
    rejections.flush(now=11.9)
    assert _lines(caplog) == []
    rejections.rejected("pft/a/state", "bad 11", now=12.3)  # flushes first, then counts
    assert _lines(caplog) == [
        (logging.WARNING, "1 more rejected on pft/a/state in the last 1.3 s; last: bad 10")
    ]
    rejections.flush(now=13.3)
    assert _lines(caplog) == [
        (logging.WARNING, "1 more rejected on pft/a/state in the last 1.0 s; last: bad 11")
    ]
    # a quiet second on both keys: the next rejection on each is logged in full again
    rejections.flush(now=14.3)
    rejections.rejected("pft/a/state", "bad 12", now=14.4)
    rejections.rejected("pft/a/tube", "no JSON again", logging.ERROR, now=14.4)
    assert _lines(caplog) == [
        (logging.WARNING, "pft/a/state: bad 12"),
        (logging.ERROR, "pft/a/tube: no JSON again"),
    ]


def test_final_flush_writes_what_is_pending_at_the_highest_level(caplog):
    caplog.set_level(logging.DEBUG, logger=LOGGER)
    rejections = bus.RejectionLog(logging.getLogger(LOGGER), period=1.0)
    rejections.rejected("k", "first", now=0.0)
    rejections.rejected("k", "second", logging.INFO, now=0.2)
    rejections.rejected("k", "third", logging.ERROR, now=0.3)
    rejections.flush(now=0.4)
    assert _lines(caplog) == [(logging.WARNING, "k: first")]
    rejections.flush(now=0.5, final=True)
    summary = "2 more rejected on k in the last 0.5 s; last: third"
    assert _lines(caplog) == [(logging.ERROR, summary)]
    rejections.flush(now=5.0, final=True)  # nothing left
    assert _lines(caplog) == []


@pytest.mark.parametrize("period", [0.0, -1.0, math.nan, math.inf])
def test_period_must_be_positive(period):
    with pytest.raises(ValueError, match="rejection log period"):
        bus.RejectionLog(logging.getLogger(LOGGER), period=period)


RATE = 1000.0
"""Malformed states put per second in the burst."""
BURST = 1.5
"""Length of the burst [s]."""

_FULL = re.compile(r"pft\.executor \w+ (pft/athlete/(state|tube)): ")
_SUMMARY = re.compile(
    r"pft\.executor \w+ (\d+) more rejected on (pft/athlete/(state|tube)) "
    r"in the last ([0-9.]+) s; last: "
)


def _counted(log: str) -> dict[str, list[tuple[int, float]]]:
    """Per key, its rejection lines: (rejections the line accounts for, window [s])."""
    out: dict[str, list[tuple[int, float]]] = {fn.KEYS.state: [], fn.KEYS.tube: []}
    for line in log.splitlines():
        if m := _SUMMARY.search(line):
            out[m.group(2)].append((int(m.group(1)), float(m.group(4))))
        elif m := _FULL.search(line):
            out[m.group(1)].append((1, 0.0))
    return out


def test_a_garbage_burst_costs_the_daemon_a_few_log_lines_that_count_every_rejection(
    system, tmp_path
):
    rng = np.random.default_rng(11)
    states = [g.payload for g in fn.garbage_states(rng)]
    valid = fn.write_scene(tmp_path / "scene").tube_bytes
    tubes = [g.payload for g in fn.garbage_tubes(valid, rng) if g.name != "oversized"]
    session = system.session
    rec = fn.Recorder(session)
    system.start("executor", fn.executor_argv(system.port))
    system.wait_alive(["executor"], timeout=60.0)
    rec.wait_status(lambda m: m.status.mode == "idle", timeout=30.0, what="idle")
    state_pub = session.declare_publisher(
        fn.KEYS.state, congestion_control=zenoh.CongestionControl.BLOCK
    )
    n = int(RATE * BURST)
    t0 = time.monotonic()
    for k in range(n):
        state_pub.put(states[k % len(states)])
        if k % 100 == 0:
            session.put(fn.KEYS.tube, tubes[(k // 100) % len(tubes)])
        delay = t0 + (k + 1) / RATE - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    burst = time.monotonic() - t0
    _, last = rec.wait_status(
        lambda m: m.extra["states_rejected"] == n,
        timeout=10.0,
        what=f"all {n} states rejected",
    )
    time.sleep(1.5)  # a quiet second: the last summaries are written
    last = rec.newest_status()
    assert system.stop("executor").code == 0
    log = system.output("executor")
    lines = _counted(log)
    for key, topic in ((fn.KEYS.state, "states"), (fn.KEYS.tube, "tubes")):
        counted = lines[key]
        # the status counts each rejection, the log accounts for each, in a few lines
        assert sum(c for c, _ in counted) == last.extra[f"{topic}_rejected"] > 0, (key, counted)
        assert 1 <= len(counted) <= 2 + math.ceil(burst), (key, counted)
        assert counted[0][1] == 0.0  # the first one in full
        assert all(window >= 1.0 for _, window in counted[1:]), counted
    assert last.extra["states_rejected"] == n
    assert "state_rejected" in last.extra and "tube_rejected" in last.extra
    print(
        f"FIGURE rejection log: {n} malformed states in {burst:.2f} s and "
        f"{last.extra['tubes_rejected']} rejected tubes cost the daemon "
        f"{len(lines[fn.KEYS.state])} + {len(lines[fn.KEYS.tube])} log lines "
        f"(state lines account for {[c for c, _ in lines[fn.KEYS.state]]})"
    )
