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

"""The live view of a lockstep sim_node: what it shows equals what the sim published."""

import numpy as np
import pytest

from transelevator_ros.core.description import AXIS_VECTORS, JOINT_ORIGINS
from transelevator_ros.tools.view_live import ViewNode
from view_helpers import close, read_rrd, recording_to, series, translations

NAMESPACE = '/aisle3'
TOPICS = {f'{NAMESPACE}/joint_states', f'{NAMESPACE}/pot_voltages',
          f'{NAMESPACE}/applied_voltages', '/diagnostics'}
S = 1_000_000_000


@pytest.mark.transelevator_sim({'lockstep': True, 'publish_rate': 50.0}, namespace=NAMESPACE)
def test_the_live_view_shows_every_sample_of_a_lockstep_run_as_the_sim_sent_it(
        transelevator_sim, tmp_path):
    sim = transelevator_sim
    stream, scene = recording_to(tmp_path / 'live.rrd')
    view = ViewNode(scene, [NAMESPACE], context=sim.context)
    sim.add_node(view)
    sim.spin_until(lambda: TOPICS <= set(view.topics),
                   message=f'the view found only {sorted(view.topics)}')
    sim.wait_matched()         # the sim has matched the view's readers, made before the probe
    start = sim.reset()
    sim.advance(start + 0.6, (14.0, 10.0, 4.0))
    end = sim.advance(start + 1.0, (-8.0, 0.0, -4.0)).stamp
    sim.spin_until(lambda: scene.latest.get(f'{NAMESPACE}/joint_states') == end
                   and scene.latest.get(f'{NAMESPACE}/pot_voltages') == end)
    close(stream)
    data = read_rrd(tmp_path / 'live.rrd')

    states = [s for s in sim.states if s.stamp > start * S]   # after the reset sample
    stamps = [s.stamp for s in states]
    assert len(stamps) == 50 and stamps[-1] == end   # 1 s at 50 Hz
    shown, positions = series(data, '/signals/joint_states/position/aisle3')
    keep = shown > start * S
    assert shown[keep].tolist() == stamps
    assert np.array_equal(positions[keep], [s.position for s in states])
    q = np.array([s.position for s in states])
    assert np.ptp(q, axis=0).min() > 1e-3               # every axis moved
    for k, link in enumerate(('carriage_link', 'carriage_link/lift_link',
                              'carriage_link/lift_link/fork_link')):
        when, where = translations(data, f'/world/aisle3/{link}')
        expected = np.array(JOINT_ORIGINS[k]) + np.outer(q[:, k], AXIS_VECTORS[k])
        assert np.allclose(where[when > start * S], expected, rtol=0, atol=1e-7)

    pots = [p for p in sim.pots if p.stamp > start * S]
    shown, values = series(data, '/signals/pot_voltages/aisle3')
    keep = shown > start * S
    assert shown[keep].tolist() == [p.stamp for p in pots]
    assert np.array_equal(values[keep], [p.values for p in pots])

    shown, values = series(data, '/signals/applied_voltages/aisle3')
    changes = {s: tuple(v) for s, v in zip(shown.tolist(), values.tolist())}
    assert {a.stamp: a.values for a in sim.applied if a.stamp > start * S}.items() <= (
        changes.items())
    assert list(changes.values())[-1] == (-8.0, 0.0, -4.0)

    texts = [text for name, columns in data.items() if name.startswith('/diagnostics/')
             for _, text in columns.get('TextLog:text', [])]
    assert any('simulation' in name for name in data if name.startswith('/diagnostics/'))
    assert texts, 'no diagnostic status shown'
