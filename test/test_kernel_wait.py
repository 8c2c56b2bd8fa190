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

"""A paced clock is anchored only once the compiled kernel is loaded (a load is not a slip)."""

import types

from transelevator_ros.core import kernel_loader
from transelevator_ros.nodes import fleet_node, sim_node


class Recorder:
    """Records the order of the kernel wait and the pacer's anchor."""

    def __init__(self):
        self.calls = []

    def wait(self):
        self.calls.append('wait for the kernel')

    def anchor(self, step, wall):
        self.calls.append('anchor')


def test_the_loaded_kernel_is_what_a_run_takes_after_the_wait():
    kernel_loader.wait_for_kernel()
    assert kernel_loader.kernel_expected()   # numba is declared: the kernel is expected
    assert kernel_loader.compiled_kernel(load=False) is not None, 'loaded by the wait'


def test_sim_node_anchors_its_paced_clock_after_the_kernel_load(monkeypatch):
    recorder = Recorder()
    monkeypatch.setattr(sim_node, 'wait_for_kernel', recorder.wait)
    fake = types.SimpleNamespace(
        _tick_timer=None, pacer=types.SimpleNamespace(anchor=recorder.anchor),
        core=types.SimpleNamespace(step=0), _lockstep=True, _factor=1.0,
        create_timer=lambda period, callback, clock: None, _steady=None,
        _lockstep_tick=None)
    sim_node.TranselevatorSimulator._restart_schedule(fake)
    assert recorder.calls == ['wait for the kernel', 'anchor']


def test_a_fleet_anchors_its_clock_after_the_kernel_load(monkeypatch):
    recorder = Recorder()
    monkeypatch.setattr(fleet_node, 'wait_for_kernel', recorder.wait)
    monkeypatch.setattr(fleet_node.threading, 'Thread', lambda **kw: types.SimpleNamespace(
        start=lambda: recorder.calls.append('stepping thread')))
    fake = types.SimpleNamespace(pacer=types.SimpleNamespace(anchor=recorder.anchor), step=0,
                                 _run=None)
    fleet_node.Fleet.start(fake)
    assert recorder.calls == ['wait for the kernel', 'anchor', 'stepping thread']
