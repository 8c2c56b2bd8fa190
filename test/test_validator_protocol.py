# Copyright 2026 The transelevator_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The drive protocol without a ROS graph: schedule files, the reset marker, the window.

The lockstep simulator is emulated in this process with the core that sim_node runs
(:class:`~transelevator_ros.core.simulation.Simulation` and its publish grid): a stamped
command queues at its step and moves the horizon to it; the simulator publishes every sample
up to the horizon.  Driven by :class:`WindowedSender`, it must apply every change point at
its step (nothing late), never run more than the window ahead of the samples taken, and
reproduce ``simulate.run`` on the same schedule exactly.
"""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from transelevator_ros.core.drive_protocol import (
    DriveSchedule, grid_end, hold_for, ResetMarker, schedule_from_csv,
    schedule_from_reference, ScheduleError, STOP, window_for, WindowedSender)
from transelevator_ros.core.metrics import NS_PER_S
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.core.pacing import PublishGrid
from transelevator_ros.core.reference import load_reference
from transelevator_ros.core.simulation import Simulation, step_of_time
from transelevator_ros.tools.simulate import InputSchedule, run

MS = 1_000_000
PHYSICS = 1000.0


def schedule(rows):
    """Return a DriveSchedule of (t in ms, (U1, U2, U3)) rows."""
    return DriveSchedule(np.array([t * MS for t, _ in rows], dtype=np.int64),
                         np.array([u for _, u in rows], dtype=float), 'test')


class LockstepSim:
    """sim_node's lockstep, in this process: the core, the grid, the horizon."""

    def __init__(self, publish_rate=100.0, start_step=0, timeout=0.5):
        self.core = Simulation(TranselevatorModel(), PHYSICS, command_timeout=timeout)
        self.grid = PublishGrid(PHYSICS, publish_rate)
        self.core.advance_to(start_step)
        self.core.reset((0.0, 0.0, 0.0))
        self.grid.restart(self.core.step)
        self.horizon = self.core.step
        self.samples = []   # (stamp ns, positions)
        self.late = 0
        self._publish(self.core.step)

    def _publish(self, target):
        steps = self.grid.due_until(target)
        if steps:
            states = self.core.advance_to(steps[-1], steps)
            self.samples += [(round(s * NS_PER_S / PHYSICS), x[0::3].copy())
                             for s, x in zip(steps, states)]
            self.grid.consume(len(steps))

    def command(self, stamp, values):
        outcome = self.core.command(values, step_of_time(stamp / NS_PER_S, PHYSICS),
                                    immediate=False)
        self.late += outcome.late
        self.horizon = max(self.horizon, outcome.step)

    def run_to_horizon(self):
        self._publish(self.horizon)
        self.core.advance_to(self.horizon)


def drive(rows, duration_ms, window_ms, publish_rate=100.0, start_step=0):
    """Drive the emulated lockstep sim; return (sim, t0, the largest lead over the samples)."""
    sim = LockstepSim(publish_rate, start_step)
    t0 = sim.samples[-1][0]
    sender = WindowedSender(schedule(rows), t0, t0 + duration_ms * MS, window_ms * MS,
                            hold_for(0.5))
    lead = 0
    period = round(NS_PER_S / publish_rate)
    taken = 0
    while True:
        latest = sim.samples[-1][0]
        for stamp, values in sender.advance(latest):
            sim.command(stamp, values)
        lead = max(lead, sim.horizon * MS - sim.samples[taken][0])
        sim.run_to_horizon()
        taken = len(sim.samples) - 1
        if sender.done and grid_end(sender.end, period, sim.samples[-1][0]):
            return sim, t0, lead
        assert sim.samples[-1][0] > latest, 'each window holds a sample: no deadlock'


def offline_positions(rows, duration_ms):
    times = np.array([t / 1000 for t, _ in rows])
    result = run(TranselevatorModel(), InputSchedule(times, np.array([u for _, u in rows],
                                                                     dtype=float)),
                 duration_ms / 1000, 1 / PHYSICS)
    return result.states[:, [0, 3, 6]]


def test_the_emulated_lockstep_drive_is_the_offline_run_step_for_step():
    rows = [(0, (14.0, 10.0, 4.0)), (3, (-20.0, 0.0, -4.0)), (4, (5.0, 24.0, 1.0)),
            (250, (0.0, -3.0, 2.0)), (251, (24.0, 0.0, 0.0))]
    sim, t0, lead = drive(rows, 600, 200, start_step=1234)
    assert sim.late == 0
    expected = offline_positions(rows, 600)
    got = {round((stamp - t0) / MS): q for stamp, q in sim.samples}
    assert sorted(got) == list(range(0, 601, 10))
    for k, q in got.items():
        np.testing.assert_allclose(q, expected[k], rtol=0, atol=1e-12)
    assert lead <= 200 * MS


@settings(deadline=None, max_examples=25)
@given(changes=st.lists(st.tuples(st.integers(1, 499), st.floats(-24, 24), st.floats(-24, 24),
                                  st.floats(-24, 24)), max_size=40),
       window=st.integers(20, 400), rate=st.sampled_from([50.0, 100.0, 250.0]))
def test_any_schedule_and_window_apply_on_time_and_never_run_ahead(changes, window, rate):
    rows = {0: (1.0, 2.0, 3.0)}
    for t, *u in changes:
        rows[t] = tuple(u)
    rows = sorted(rows.items())
    sim, t0, lead = drive(rows, 500, window, rate)
    assert sim.late == 0, 'every command reached the simulator before its step'
    assert lead <= window * MS
    applied = sim.core.drain_applied()
    steps = np.array([step for step, _ in applied])
    start = t0 // MS
    for step in range(start, start + 501):   # the input in force at every step
        in_force = applied[int(np.searchsorted(steps, step, side='right')) - 1][1]
        wanted = [u for t, u in rows if t <= step - start][-1] if step < start + 500 else STOP
        assert in_force == pytest.approx(wanted), step


def test_a_window_shorter_than_a_period_is_widened_and_a_long_one_shortened():
    assert window_for(0.001, 10 * MS, True, 1.0)[0] == 20 * MS
    assert window_for(5.0, 10 * MS, True, 1.0)[0] == 500 * MS
    assert window_for(0.2, None, True, 1.0)[0] == 200 * MS
    assert window_for(0.2, 10 * MS, False, 1.5)[0] == 1500 * MS
    assert hold_for(0.5) == 250 * MS and hold_for(0.0) == 0 and hold_for(None) == 100 * MS


def test_the_reset_step_is_the_first_repeated_stamp():
    marker = ResetMarker()
    for stamp in (10, 20, 30, 37):     # the old grid, then the reset's phase-shifted sample
        assert marker.add(stamp) is None
    assert marker.add(37) == 37        # the second reset, at the same step
    assert marker.add(47) == 37


def test_a_reset_on_the_grid_gives_its_stamp_on_the_first_repeat():
    marker = ResetMarker()
    for stamp in (10, 20, 30):
        marker.add(stamp)
    assert marker.add(30) == 30        # the last old sample and the first reset's


def test_stopping_overrides_every_change_point_already_sent():
    sender = WindowedSender(schedule([(0, (1.0, 1.0, 1.0)), (50, (2.0, 2.0, 2.0)),
                                      (90, (3.0, 3.0, 3.0))]), 1000 * MS, 2000 * MS, 100 * MS)
    sent = sender.advance(1000 * MS)
    assert [t for t, _ in sent] == [1000 * MS, 1050 * MS, 1090 * MS, 1100 * MS]
    stop = sender.stop(1020 * MS)
    assert stop == [(1020 * MS, STOP), (1050 * MS, STOP), (1090 * MS, STOP), (1100 * MS, STOP)]


def test_the_last_sample_before_an_end_off_the_grid_ends_the_drive():
    assert grid_end(1005 * MS, 10 * MS, 1000 * MS)
    assert not grid_end(1000 * MS, 10 * MS, 990 * MS + 1)   # the sample at the end is due
    assert grid_end(1000 * MS, None, 1000 * MS)
    assert not grid_end(1005 * MS, None, 1000 * MS)


def test_a_schedule_file_starts_at_zero_and_bad_ones_are_refused(tmp_path):
    path = tmp_path / 'prbs.csv'
    path.write_text('t,U1,U2,U3\n-1,9,9,9\n0.0,1,2,3\n0.001,4,5,6\n')
    loaded = schedule_from_csv(path)
    assert loaded.times.tolist() == [0, MS] and loaded.values.tolist()[0] == [1, 2, 3]
    assert loaded.value_at(500_000) == (1.0, 2.0, 3.0)
    path.write_text('t,U1,U2,U3\n0.5,1,2,3\n')
    with pytest.raises(ScheduleError, match='the first time must be <= 0'):
        schedule_from_csv(path)
    path.write_text('t,U1,U2,U3\n0,1,2,3\n0.0000000001,1,2,3\n')
    with pytest.raises(ScheduleError, match='less than 1 ns apart'):
        schedule_from_csv(path)
    path.write_text('t,U1,U2\n0,1,2\n')
    with pytest.raises(ScheduleError, match='missing column'):
        schedule_from_csv(path)


def test_the_papers_reference_drives_its_constant_inputs():
    paper = load_reference('paper')
    loaded = schedule_from_reference(paper)
    assert loaded.times.tolist() == [0]
    assert loaded.value_at(10 * NS_PER_S) == tuple(float(s.values[0]) for s in paper.inputs)
