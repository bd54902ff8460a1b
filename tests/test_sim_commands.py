"""Which commands the simulated robot applies (``pft.services.robot.SimulatedRobot``, no bus).

A command is applied only when it is numbered, newer than the last one applied (a higher
sequence number of the same epoch, or a new epoch) and answers a recent state; the others are
counted as replayed, reordered or stale and do not feed the watchdog.
"""

import numpy as np
import pytest

from executor.state import Command
from pft import codec
from pft.services.robot import SimSettings, SimSettingsError, SimulatedRobot


@pytest.fixture
def sim():
    return SimulatedRobot(SimSettings(robot="ur5", dt=0.02, command_timeout=0.2))


def payload(sim, seq, epoch=3, stamp=None, offset=0.0):
    q = np.asarray(sim.plant.state.q[sim.robot.joint_slice_q]) + offset
    t = sim.plant.time if stamp is None else stamp
    command = Command(t, q, np.zeros(sim.n_joints), False, seq=seq, epoch=epoch)
    return codec.encode_command(command)


def test_newer_commands_are_applied_and_old_ones_are_not(sim):
    for _ in range(5):
        sim.step()
    assert sim.offer_command(payload(sim, 2))
    late_arrival = payload(sim, 1)  # sent before seq 2, arrives after it
    sim.step()
    assert not sim.offer_command(late_arrival)
    assert sim.commands_reordered == 1 and sim.seq == 2
    assert sim.last_refusal.startswith("reordered: seq 1 arrived after seq 2 of epoch 3")
    again = payload(sim, 3)
    assert sim.offer_command(again)
    assert not sim.offer_command(again)  # the same bytes twice: a replay
    assert sim.commands_replayed == 1
    assert "seen before" in sim.last_refusal
    facts = sim.facts()
    assert (facts["command_epoch"], facts["command_seq"]) == (3, 3)
    assert facts["commands_replayed"] == 1 and facts["commands_reordered"] == 1


def test_commands_answering_old_or_future_states_are_stale(sim):
    for _ in range(20):
        sim.step()
    now = sim.plant.time
    assert not sim.offer_command(payload(sim, 1, stamp=now - 0.25))
    assert sim.last_refusal.startswith("stale: answers the state of")
    assert not sim.offer_command(payload(sim, 2, stamp=now + 0.5))
    assert sim.last_refusal.startswith("from the future")
    assert sim.commands_stale == 2 and sim.seq == 0 and sim.holding
    assert sim.offer_command(payload(sim, 3, stamp=now - 0.1))
    assert not sim.holding


def test_a_new_epoch_is_taken_when_it_answers_a_recent_state(sim):
    sim.step()
    assert sim.offer_command(payload(sim, 50, epoch=3))
    assert sim.offer_command(payload(sim, 1, epoch=4))  # a restarted executor
    assert (sim.epoch, sim.seq, sim.epoch_changes) == (4, 1, 1)
    for _ in range(20):
        sim.step()
    old_epoch = payload(sim, 51, epoch=3, stamp=sim.plant.time - 0.3)
    assert not sim.offer_command(old_epoch)
    assert sim.commands_stale == 1 and sim.epoch == 4


def test_unnumbered_commands_are_rejected(sim):
    sim.step()
    assert not sim.offer_command(payload(sim, 0, epoch=0))
    assert sim.commands_rejected == 1
    assert "unnumbered (seq 0" in sim.last_error


def test_only_applied_commands_feed_the_watchdog(sim):
    sim.step()
    assert sim.offer_command(payload(sim, 1, offset=0.01))
    captured = payload(sim, 1, offset=0.01)
    for _ in range(5):
        sim.step()
    assert not sim.holding
    for _ in range(15):  # 0.3 s of replays only: the watchdog trips and the robot holds
        sim.offer_command(captured)
        sim.step()
    assert sim.holding and sim.watchdog_trips == 1
    assert sim.commands_replayed == 15


def test_max_command_age_is_checked():
    with pytest.raises(SimSettingsError, match="max_command_age"):
        SimSettings(max_command_age=0.0)
    assert SimSettings(command_timeout=0.3).command_age == 0.3
    assert SimSettings(max_command_age=0.05).command_age == 0.05
