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

"""``transelevator view`` on recordings: what it shows, read back from its .rrd file."""

import os
from pathlib import Path
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import rerun as rr

from transelevator_ros.core import description
from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.tools.bag_messages import write_bag
from transelevator_ros.tools.simulate import InputSchedule, run
from transelevator_ros.tools.view import replay, ViewError
from transelevator_ros.tools.view_scene import FLEET_PITCH
from view_helpers import close, read_rrd, recording_to, series, translations

S = 1_000_000_000
ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
"""The subprocesses run this source tree, not an installed copy."""


@pytest.fixture(scope='module')
def simulated(tmp_path_factory):
    """Return a 1.5 s run with an input change at 0.5 s: simulate's bag (MCAP), its arrays."""
    model = TranselevatorModel()
    schedule = InputSchedule(np.array([0.0, 0.5]), np.array([[14.0, 10.0, 4.0],
                                                             [-6.0, 0.0, -3.0]]))
    result = run(model, schedule, 1.5, 1e-3, output_rate=100.0)
    bag = tmp_path_factory.mktemp('bag') / 'run'
    write_bag(bag, result, model)
    return bag, result


@pytest.fixture(scope='module')
def shown(simulated, tmp_path_factory):
    bag, _ = simulated
    path = tmp_path_factory.mktemp('rrd') / 'run.rrd'
    stream, scene = recording_to(path)
    count = replay(scene, bag)
    close(stream)
    return count, scene, read_rrd(path)


def test_every_output_sample_is_a_series_point_at_its_simulated_time(simulated, shown):
    _, result = simulated
    _, _, data = shown
    stamps = np.rint(result.times * S).astype(np.int64)
    got_stamps, got = series(data, '/signals/pot_voltages/crane')
    assert got_stamps.tolist() == stamps.tolist()
    assert np.array_equal(got, result.outputs)           # Y1 Y2 Y3, bit for bit
    names = data['/signals/pot_voltages/crane']['SeriesLines:names']
    assert names == [(None, ['Y1', 'Y2', 'Y3'])]


def test_the_applied_inputs_are_shown_at_each_change(simulated, shown):
    _, _, data = shown
    stamps, values = series(data, '/signals/applied_voltages/crane')
    assert stamps.tolist() == [0, S // 2]
    assert values.tolist() == [[14.0, 10.0, 4.0], [-6.0, 0.0, -3.0]]
    # held between changes (step after), where the measured outputs are drawn as lines
    step_after = rr.components.InterpolationMode.StepAfter.value
    modes = {entity: data[entity]['SeriesLines:interpolation_mode'] for entity in (
        '/signals/applied_voltages/crane', '/signals/pot_voltages/crane')}
    assert modes['/signals/applied_voltages/crane'] == [(None, [step_after])]
    assert modes['/signals/pot_voltages/crane'] != [(None, [step_after])]


def test_the_joint_series_are_positions_velocities_and_efforts(simulated, shown):
    _, result = simulated
    _, _, data = shown
    model = TranselevatorModel()
    for field, expected in (('position', result.states[:, 0::3]),
                            ('velocity', result.states[:, 1::3]),
                            ('effort', model.motor_force(result.states))):
        _, got = series(data, f'/signals/joint_states/{field}/crane')
        assert np.array_equal(got, expected), field


def test_the_crane_links_move_with_the_joint_positions_on_the_description(simulated, shown):
    _, result = simulated
    _, _, data = shown
    stamps = np.rint(result.times * S).astype(np.int64)
    q = result.states[:, 0::3]
    links = ('carriage_link', 'carriage_link/lift_link', 'carriage_link/lift_link/fork_link')
    for k, link in enumerate(links):
        got_stamps, got = translations(data, f'/world/crane/{link}')
        assert got_stamps.tolist() == stamps.tolist()
        expected = np.array(description.JOINT_ORIGINS[k]) + np.outer(
            q[:, k], description.AXIS_VECTORS[k])
        assert got == pytest.approx(expected, abs=1e-7)    # float32 in Rerun
    # the carriage went somewhere: the test sees motion, not a constant
    assert np.ptp(q, axis=0).min() > 0.005


def test_the_parts_are_the_descriptions_boxes(shown):
    _, _, data = shown
    params = description.TranselevatorParams()
    boxes = description.link_boxes(params)
    parts = {'rail': '/world/crane/rail',
             'carriage_link': '/world/crane/carriage_link/parts',
             'lift_link': '/world/crane/carriage_link/lift_link/parts',
             'fork_link': '/world/crane/carriage_link/lift_link/fork_link/parts'}
    for link, path in parts.items():
        frame = description.BASE_LINK if link == 'rail' else link
        mine = [b for b in boxes if b.link == frame]
        assert data[path]['Boxes3D:labels'] == [(None, [b.part for b in mine])]
        (_, centres), = data[path]['Boxes3D:centers']
        (_, halves), = data[path]['Boxes3D:half_sizes']
        assert np.allclose(centres, [b.centre for b in mine], rtol=0, atol=1e-7)
        assert np.allclose(np.multiply(halves, 2), [b.size for b in mine], rtol=0, atol=1e-7)
    (_, labels), = data['/world/crane/rack']['Boxes3D:labels']
    assert labels == [b.part for b in description.rack_boxes(params)]


def scene_with(tmp_path, feed):
    path = tmp_path / 'x.rrd'
    stream, scene = recording_to(path)
    feed(scene)
    close(stream)
    return scene, read_rrd(path)


def joint_message(stamp, positions):
    return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(
        sec=stamp // S, nanosec=stamp % S)), name=['x_travel', 'z_lift', 'y_fork'],
        position=positions, velocity=[], effort=[])


def test_every_crane_of_a_fleet_stands_in_its_own_place(tmp_path):
    def feed(scene):
        for topic in ('/aisle1/joint_states', '/aisle2/joint_states', '/aisle1/joint_states'):
            scene.take(topic, 'sensor_msgs/msg/JointState', joint_message(S, [0.1, 0.2, 0.0]))
    scene, data = scene_with(tmp_path, feed)
    assert scene.cranes == {'aisle1': 0, 'aisle2': 1}
    for k, name in enumerate(('aisle1', 'aisle2')):
        ((when, (offset,)),) = data[f'/world/{name}']['Transform3D:translation']
        assert when is None and offset == pytest.approx([0.0, k * FLEET_PITCH, 0.0])
        _, values = series(data, f'/signals/joint_states/position/{name}')
        assert values.tolist() == [[0.1, 0.2, 0.0]] * (2 if k == 0 else 1)
    assert '/signals/joint_states/velocity/aisle1' not in data   # an empty field: no series


def test_every_diagnostic_status_is_shown_with_its_numeric_values(tmp_path):
    status = SimpleNamespace(name='monitor: residual x', level=b'\x01', message='drifting',
                             values=[SimpleNamespace(key='residual (V)', value='0.25'),
                                     SimpleNamespace(key='mode', value='paced'),
                                     SimpleNamespace(key='bad', value='nan')])
    array = SimpleNamespace(header=joint_message(2 * S, []).header, status=[status])

    def feed(scene):
        assert scene.take('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', array)
        assert not scene.take('/markers', 'visualization_msgs/msg/MarkerArray', array)
    _, data = scene_with(tmp_path, feed)
    escape = rr.escape_entity_path_part
    path = f'/diagnostics/{escape("monitor: residual x")}'
    assert data[path]['TextLog:text'] == [
        (2 * S, ['WARN: drifting | residual (V) = 0.25, mode = paced, bad = nan'])]
    assert data[path]['TextLog:level'] == [(2 * S, ['WARN'])]
    assert series(data, f'{path}/{escape("residual (V)")}')[1].tolist() == [[0.25]]
    assert not any(name.startswith(path + '/mode') for name in data)


def test_a_namespace_filter_shows_only_that_crane_and_the_diagnostics(tmp_path):
    from transelevator_ros.tools.view import wanted_topic
    assert wanted_topic('/aisle2/joint_states', 'sensor_msgs/msg/JointState', ['/aisle2'])
    assert not wanted_topic('/aisle1/joint_states', 'sensor_msgs/msg/JointState', ['aisle2'])
    assert wanted_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', ['aisle2'])
    assert not wanted_topic('/aisle2/voltage_cmd', 'std_msgs/msg/Float64MultiArray', None)


def view_cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.cli', 'view', *args],
                          capture_output=True, text=True, cwd=cwd, env=ENV, timeout=300)


def test_the_command_replays_a_bag_into_a_new_file_and_never_overwrites_one(
        simulated, tmp_path):
    bag, result = simulated
    done = view_cli(str(bag), '--save', 'out.rrd', '--no-viewer', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert f'{2 * result.times.size + 2} messages of 3 topics' in done.stderr
    data = read_rrd(tmp_path / 'out.rrd')
    assert series(data, '/signals/pot_voltages/crane')[1].shape == result.outputs.shape
    before = (tmp_path / 'out.rrd').read_bytes()
    again = view_cli(str(bag), '--save', 'out.rrd', '--no-viewer', cwd=tmp_path)
    assert again.returncode == 2 and again.stderr.strip().splitlines() == [
        'view: error: out.rrd exists: not overwritten (choose a new name)']
    assert (tmp_path / 'out.rrd').read_bytes() == before


@pytest.mark.parametrize(('content', 'message'), [
    (None, 'no such bag directory or MCAP file'),
    (b'\x89MCAP0\r\n this is not an MCAP file', 'not a readable rosbag2 bag or MCAP file'),
], ids=['missing', 'hostile'])
def test_a_bad_recording_is_one_line_and_writes_nothing(tmp_path, content, message):
    source = tmp_path / 'in.mcap'
    if content is not None:
        source.write_bytes(content)
    done = view_cli(str(source), '--save', 'out.rrd', '--no-viewer', cwd=tmp_path)
    assert done.returncode == 2
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith('view: error: ') and message in line
    assert not list(tmp_path.glob('out.rrd*'))


def test_a_bag_without_crane_topics_says_what_it_has(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/voltage_cmd', 'std_msgs/msg/Float64MultiArray',
                                           typestore=store)
        writer.write(connection, 1, bytes(store.serialize_cdr(
            store.types['std_msgs/msg/Float64MultiArray'](
                layout=store.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                data=np.zeros(3)), 'std_msgs/msg/Float64MultiArray')))
    stream, scene = recording_to(tmp_path / 'x.rrd')
    with pytest.raises(ViewError, match=r'no topic to show .* it has: /voltage_cmd '
                       r'\(std_msgs/msg/Float64MultiArray\)'):
        replay(scene, tmp_path / 'bag')
    close(stream)


def test_the_validators_bag_replays_namespace_by_namespace_past_a_corrupt_message(
        tmp_path, capsys):
    from rosbags.typesys import get_typestore, Stores
    from transelevator_ros.core.bagio import BagWriter
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    bag = BagWriter(tmp_path / 'bag')           # the validator's writer
    joints = {ns: bag.add_topic(f'/{ns}/joint_states', 'sensor_msgs/msg/JointState')
              for ns in ('aisle1', 'aisle2')}
    pots = bag.add_topic('/aisle2/pot_voltages', 'geometry_msgs/msg/Vector3Stamped')
    for k in range(5):
        stamp = types['builtin_interfaces/msg/Time'](sec=0, nanosec=10_000_000 * k)
        header = types['std_msgs/msg/Header'](stamp=stamp, frame_id='')
        for n, (ns, channel) in enumerate(joints.items()):
            message = types['sensor_msgs/msg/JointState'](
                header=header, name=['x_travel', 'z_lift', 'y_fork'],
                position=np.array([0.01 * k, 0.02 * n, 0.0]), velocity=np.zeros(3),
                effort=np.zeros(3))
            bag.write(channel, 10_000_000 * k, bytes(store.serialize_cdr(
                message, 'sensor_msgs/msg/JointState')))
        vector = types['geometry_msgs/msg/Vector3Stamped'](
            header=header, vector=types['geometry_msgs/msg/Vector3'](x=k, y=3.0, z=2.0))
        raw = bytes(store.serialize_cdr(vector, 'geometry_msgs/msg/Vector3Stamped'))
        bag.write(pots, 10_000_000 * k, raw[:10] if k == 2 else raw)   # one cut short
    bag.close()
    stream, scene = recording_to(tmp_path / 'x.rrd')
    assert replay(scene, tmp_path / 'bag', ['aisle2']) == 9
    close(stream)
    assert '1 unreadable message(s) skipped' in capsys.readouterr().err
    data = read_rrd(tmp_path / 'x.rrd')
    assert scene.cranes == {'aisle2': 0} and not any('aisle1' in name for name in data)
    stamps, values = series(data, '/signals/pot_voltages/aisle2')
    assert stamps.tolist() == [0, 10_000_000, 30_000_000, 40_000_000]
    assert values.tolist() == [[k, 2.0, 3.0] for k in (0, 1, 3, 4)]   # Y1 Y2 Y3 = x z y
    _, where = translations(data, '/world/aisle2/carriage_link')
    assert where[:, 0] == pytest.approx([0.01 * k for k in range(5)])


def test_without_the_view_extra_the_command_says_how_to_install_it(tmp_path):
    code = ('import importlib.abc, sys\n'
            'class Hide(importlib.abc.MetaPathFinder):\n'
            '    def find_spec(self, name, path=None, target=None):\n'
            '        if name.split(".")[0] in ("rerun", "rerun_bindings"):\n'
            '            raise ImportError("hidden")\n'
            'sys.meta_path.insert(0, Hide())\n'
            'from transelevator_ros.tools.cli import main\n'
            'sys.exit(main(["view", "--no-viewer", "--save", "out.rrd"]))\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=tmp_path, env=ENV, timeout=300)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        'view: error: the view needs rerun-sdk, not installed: '
        "pip install 'transelevator_ros[view]'"]


def test_without_a_display_the_native_viewer_is_refused_with_the_ways_that_work(
        simulated, tmp_path):
    bag, _ = simulated
    env = {k: v for k, v in ENV.items() if k not in ('DISPLAY', 'WAYLAND_DISPLAY')}
    done = subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.cli', 'view',
                           str(bag), '--save', 'out.rrd'], capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=300)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        'view: error: no display for the native viewer: use --web (a browser on this '
        'machine, or SSH port forwarding) or --save FILE.rrd']
    assert list(tmp_path.iterdir()) == []
