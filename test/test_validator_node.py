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
validator_node driving a live sim_node subprocess (real rclpy, real DDS, no launch).

The simulator runs in lockstep (it advances only as far as the validator's stamped schedule
allows) or paced; the recorded positions are checked against ``transelevator simulate`` on
the same schedule and eq. 52 against the same computation on the offline outputs; the bag
is read back with ``rosbags``.
"""

import signal

import numpy as np
import pytest
from ros_helpers import node_process, ros_context, stop_process, write_float64_bag

from transelevator_ros.core.metrics import make_signal, NS_PER_S, rmse, shifted, Window
from transelevator_ros.core.reference import load_reference
from validator_helpers import (by_stamp, LOCKSTEP_SIM, Output, PACED_SIM, prbs_csv,
                               read_bag, read_report, run_validator, simulate_csv, stamp_ns,
                               start_sim, Watcher)

COMMAND_TOPICS = ('/x/voltage_cmd', '/z/voltage_cmd', '/y/voltage_cmd')
OUTPUT_TOPICS = ('/x/pot_voltage', '/z/pot_voltage', '/y/pot_voltage')
STEP = 1_000_000
"""ns per physics step (1 kHz)."""


@pytest.fixture
def sim():
    process = start_sim()
    yield process
    stop_process(process)


def positions(messages, report, topic='/joint_states'):
    t0, end = report['window']['t0_ns'], report['window']['end_ns']
    return by_stamp(messages, topic, t0, end, lambda m: list(m.position))


def offline_scores(table, report, inputs):
    """Eq. 52 of the offline run (outputs on the 10 ms grid, inputs per physics step)."""
    t0, end = report['window']['t0_ns'], report['window']['end_ns']
    paper = load_reference('paper')
    stamps = t0 + np.round(table['t'] * 1e9).astype(np.int64)
    outputs = [make_signal(f'Y{k}', stamps, table[f'Y{k}']) for k in (1, 2, 3)]
    steps = t0 + np.round(inputs['t'] * 1e9).astype(np.int64)
    applied = [make_signal(f'U{k}', steps, inputs[f'U{k}']) for k in (1, 2, 3)]
    window = Window(t0, end)
    return (rmse([shifted(s, t0) for s in paper.outputs], outputs, window),
            rmse([shifted(s, t0) for s in paper.inputs], applied, window))


def test_a_prbs_drive_in_lockstep_records_what_simulate_computes(sim, tmp_path):
    inputs = prbs_csv(tmp_path / 'prbs.csv', 2.0)
    out = tmp_path / 'prbs'
    code, log = run_validator(out, 'drive:=true', 'duration:=2.0', f'inputs:={inputs}',
                              'max_rmse_y:=100.0')
    assert code == 0, log
    report = read_report(out)
    assert report['status'] == 'ok', report['missing']
    assert report['drive']['protocol'] == 'lockstep' and report['time_base_kind'] == 'stamped'
    assert report['window']['end_ns'] - report['window']['t0_ns'] == 2 * NS_PER_S
    assert report['window']['t0_source'].startswith('stamp of the reset sample')
    table = simulate_csv(inputs, 2.0, tmp_path / 'offline.csv')
    every_step = simulate_csv(inputs, 2.0, tmp_path / 'steps.csv', rate=1000.0)
    messages, counts = read_bag(out / 'bag')
    recorded = positions(messages, report)
    assert sorted(recorded) == list(range(201)), 'every sample of the grid, from the reset on'
    expected = np.column_stack([table['X1'], table['X4'], table['X7']])
    np.testing.assert_allclose(np.array([recorded[k] for k in range(201)]), expected,
                               rtol=0, atol=1e-9)
    e_y, e_u = offline_scores(table, report, every_step)
    assert report['rmse_y'] == pytest.approx(e_y.rmse, rel=1e-9)
    assert list(report['rmse_y_per_channel'].values()) == pytest.approx(e_y.per_channel,
                                                                        rel=1e-9)
    assert report['rmse_u'] == pytest.approx(e_u.rmse, rel=1e-9)  # the clamped schedule
    # the bag: the stamped schedule as sent, the applied record, nothing lost
    sent = [(stamp_ns(m), m.vector.x) for _, m in messages['/voltage_cmd_stamped']]
    assert sent[0] == (report['window']['t0_ns'], table['U1'][0])
    assert sent[-1][0] == report['window']['end_ns'] and sent[-1][1] == 0.0
    for topic in ('/pot_voltages', '/joint_states', '/applied_voltages'):
        assert counts[topic] == report['messages'][topic]['received'] > 0
    assert report['messages']['/pot_voltages']['lost'] == 0
    assert report['paper']['table2'] == {'rmse_u': 0.6553, 'rmse_y': 0.008, 'where': 'Table 2'}


def test_a_paced_drive_is_recorded_as_applied(tmp_path):
    process = start_sim(*PACED_SIM)
    try:
        inputs = prbs_csv(tmp_path / 'prbs.csv', 1.0, seed=5, longest_ms=100)
        out = tmp_path / 'paced'
        code, log = run_validator(out, 'drive:=true', 'duration:=1.0', f'inputs:={inputs}',
                                  'write_figure:=false')
    finally:
        stop_process(process)
    assert code == 0, log
    report = read_report(out)
    assert report['drive']['protocol'] == 'paced'
    messages, _ = read_bag(out / 'bag')
    t0 = report['window']['t0_ns']
    # what was applied, from the applied record (late commands included, as applied)
    applied = {stamp_ns(m): (m.vector.x, m.vector.z, m.vector.y)  # the last of a step wins
               for _, m in messages['/applied_voltages'] if t0 <= stamp_ns(m) < t0 + NS_PER_S}
    rows = ['t,U1,U2,U3'] + [f'{(s - t0) / 1e9!r},{u[0]!r},{u[1]!r},{u[2]!r}'
                             for s, u in sorted(applied.items())]
    (tmp_path / 'applied.csv').write_text('\n'.join(rows) + '\n')
    table = simulate_csv(tmp_path / 'applied.csv', 1.0, tmp_path / 'offline.csv')
    recorded = positions(messages, report)
    assert sorted(recorded) == list(range(101))
    np.testing.assert_allclose(np.array([recorded[k] for k in range(101)]),
                               np.column_stack([table['X1'], table['X4'], table['X7']]),
                               rtol=0, atol=1e-9)


def test_a_namespaced_crane_is_driven_with_the_events_executor(tmp_path):
    namespace = ('-r', '__ns:=/aisle3')
    process = start_sim(*LOCKSTEP_SIM, *namespace)
    try:
        code, log = run_validator(tmp_path / 'aisle3', 'drive:=true', 'duration:=1.5',
                                  'executor:=events', 'write_figure:=false',
                                  ros_args=namespace)
    finally:
        stop_process(process)
    assert code == 0, log
    report = read_report(tmp_path / 'aisle3')
    assert '/aisle3/pot_voltages' in report['messages']
    assert all(topic.startswith('/aisle3/') for topic in report['messages'])
    table = simulate_csv_constant(tmp_path, (14.0, 10.0, 4.0), 1.5)
    messages, _ = read_bag(tmp_path / 'aisle3' / 'bag')
    recorded = positions(messages, report, '/aisle3/joint_states')
    np.testing.assert_allclose(np.array([recorded[k] for k in range(151)]),
                               np.column_stack([table['X1'], table['X4'], table['X7']]),
                               rtol=0, atol=1e-9)


def simulate_csv_constant(tmp_path, voltages, duration):
    inputs = tmp_path / 'constant.csv'
    inputs.write_text('t,U1,U2,U3\n0,' + ','.join(repr(v) for v in voltages) + '\n')
    return simulate_csv(inputs, duration, tmp_path / 'constant_out.csv')


def test_the_threshold_on_e_y_sets_exit_status_one(sim, tmp_path):
    # without asking the simulator for its parameters: the lockstep window as given
    code, log = run_validator(tmp_path / 'strict', 'drive:=true', 'duration:=1.0',
                              'max_rmse_y:=0.01', 'write_figure:=false', "simulator_node:=''")
    assert code == 1, log
    report = read_report(tmp_path / 'strict')
    assert report['status'] == 'threshold_failed' and report['rmse_y'] > 0.01
    assert report['drive']['protocol'] == 'unknown' and report['drive']['window_s'] == 0.2
    assert report['messages']['/pot_voltages']['lost'] == 0


def test_a_paced_simulator_that_cannot_be_paused_is_refused_with_the_reason(tmp_path):
    process = start_sim(*PACED_SIM)
    try:
        code, log = run_validator(tmp_path / 'nopause', 'drive:=true', 'duration:=1.0',
                                  "pause_service:=''", 'startup_timeout:=5.0',
                                  'write_figure:=false')
    finally:
        stop_process(process)
    assert code == 2 and 'Traceback' not in log
    report = read_report(tmp_path / 'nopause')
    assert any('needs lockstep or a pause service' in m for m in report['missing'])
    assert report['rmse_y'] is None


def rig_reference(tmp_path, voltages, duration):
    """Write the model's outputs every 10 ms as a rig's CSV recording of the same inputs."""
    table = simulate_csv_constant(tmp_path, voltages, duration)
    rows = ['t,U1,U2,U3,Y1,Y2,Y3'] + [','.join(repr(float(v)) for v in (
        row['t'], *voltages, row['Y1'], row['Y2'], row['Y3'])) for row in table]
    (tmp_path / 'rig.csv').write_text('\n'.join(rows) + '\n')
    return table


def test_a_csv_reference_of_the_same_machine_scores_zero(sim, tmp_path):
    rig_reference(tmp_path, (12.0, 10.0, 3.0), 1.5)
    out = tmp_path / 'csv'
    code, log = run_validator(out, f'reference:={tmp_path / "rig.csv"}', 'drive:=true',
                              'duration:=1.5', 'write_figure:=false')
    assert code == 0, log
    report = read_report(out)
    assert report['reference']['kind'] == 'csv'
    # the rig's samples are the simulator's, on the same grid from the reset on
    assert report['rmse_y'] == pytest.approx(0.0, abs=1e-12)
    assert report['rmse_u'] == pytest.approx(0.0, abs=1e-12)


def test_a_bag_reference_from_a_rig_is_scored(sim, tmp_path):
    voltages = (14.0, 10.0, 4.0)
    table = simulate_csv_constant(tmp_path, voltages, 1.5)
    series = {topic: [(0, value)] for topic, value in zip(COMMAND_TOPICS, voltages)}
    for k, topic in enumerate(OUTPUT_TOPICS):
        series[topic] = [(int(round(row['t'] * 1e9)), row[f'Y{k + 1}']) for row in table]
    write_float64_bag(tmp_path / 'rig', series)
    out = tmp_path / 'bagref'
    code, log = run_validator(out, f'reference:={tmp_path / "rig"}', 'drive:=true',
                              'duration:=1.5', 'write_figure:=false')
    assert code == 0, log
    report = read_report(out)
    assert report['reference']['kind'] == 'bag'
    assert report['rmse_y'] == pytest.approx(0.0, abs=1e-12)
    assert report['rmse_u'] == pytest.approx(0.0, abs=1e-12)


def test_sigterm_while_driving_stops_the_crane_and_reports_what_was_recorded(tmp_path):
    process = start_sim(*PACED_SIM)
    out = tmp_path / 'term'
    validator = node_process('validator_node', '-p', f'output_dir:={out}', '-p', 'drive:=true',
                             '-p', 'duration:=600.0', '-p', 'write_figure:=false')
    output = Output(validator)
    try:
        with ros_context() as context:
            watcher = Watcher(context)
            try:
                output.wait_for('driving from the reset')
                assert watcher.wait(lambda w: len(w.applied) >= 1 and len(w.stamps) > 0)
                start = watcher.stamps[-1]
                assert watcher.wait(lambda w: w.stamps[-1] >= start + NS_PER_S // 2)
                code = output.stop(signal.SIGTERM)
                # the crane comes to 0 V within the commands already sent (a window)
                assert watcher.wait(lambda w: w.applied[-1][1] == (0.0, 0.0, 0.0))
            finally:
                watcher.close()
    finally:
        stop_process(process)
    # an interrupted run says so (issue 26): status interrupted, exit 3, not ok/0
    assert code == 3, output.text()
    report = read_report(out)
    assert report['interrupted'] is True and report['status'] == 'interrupted'
    assert 'status: interrupted (exit 3); interrupted by a signal after' in output.text()
    assert 0.4 < report['window']['duration_s'] < 600.0
    messages, counts = read_bag(out / 'bag')
    assert counts['/joint_states'] == report['messages']['/joint_states']['received'] > 0
    assert messages['/voltage_cmd_stamped'][-1][1].vector.x == 0.0


@pytest.mark.parametrize('params, match', [
    (('reference:=/nonexistent/rig.csv',), 'reference: /nonexistent/rig.csv: cannot read'),
    (('drive:=true', 'inputs:=/nonexistent/prbs.csv'), 'inputs: /nonexistent/prbs.csv'),
    (('duration:=-1.0',), 'parameter duration must be a finite number >= 0'),
    (('executor:=fast',), 'parameter executor must be one of'),
    (('drive:=true', 'duration:=0.0'), 'parameter duration must be > 0 s in drive mode'),
    (('duration:=fast',), 'parameter duration must be a finite number >= 0'),
    (('schedule_window:=0.0',), 'parameter schedule_window must be > 0 s'),
    (("command_topics:=['a', 'b']",), 'parameter command_topics must list 3 topic names'),
    (("output_topics:=['x/pot_voltage', 'z//pot', 'y/pot_voltage']",),
     'topic or service names:'),
], ids=['missing-reference', 'missing-inputs', 'negative-duration', 'unknown-executor',
        'drive-forever', 'text-duration', 'no-window', 'two-topics', 'invalid-topic'])
def test_bad_parameters_give_one_line_and_status_two_without_a_bag(tmp_path, params, match):
    out = tmp_path / 'bad'
    code, log = run_validator(out, *params, timeout=60)
    assert code == 2
    assert match in log and 'Traceback' not in log
    assert not (out / 'bag').exists()
    report = read_report(out)
    assert report['status'] == 'error' and match in report['error']


def test_a_malformed_csv_or_a_bag_without_the_topics_is_refused(tmp_path):
    bad_csv = tmp_path / 'bad.csv'
    bad_csv.write_text('t,U1,U2,U3,Y1,Y2,Y3\n0,1,2,3,4,5,x\n')
    code, log = run_validator(tmp_path / 'a', f'reference:={bad_csv}', timeout=60)
    assert code == 2 and "line 2, column Y3: 'x' is not a number" in log
    assert 'Traceback' not in log
    write_float64_bag(tmp_path / 'rig', {'/other': [(0, 1.0)]})
    code, log = run_validator(tmp_path / 'b', f'reference:={tmp_path / "rig"}', timeout=60)
    assert code == 2 and 'bag has no topic(s) /x/voltage_cmd' in log
    assert 'Traceback' not in log


def test_an_output_dir_with_a_bag_is_not_overwritten(tmp_path):
    (tmp_path / 'used' / 'bag').mkdir(parents=True)
    code, log = run_validator(tmp_path / 'used', timeout=60)
    assert code == 2 and 'already holds bag/ from an earlier run' in log


def test_no_messages_gives_a_report_saying_so_and_an_empty_readable_bag(tmp_path):
    out = tmp_path / 'silent'
    code, log = run_validator(out, 'duration:=1.0', 'startup_timeout:=1.0', timeout=60)
    assert code == 2 and 'Traceback' not in log
    report = read_report(out)
    assert report['status'] == 'incomplete'
    assert report['missing'] == ['no messages on any recorded topic within startup_timeout '
                                 '1.0 s']
    _, counts = read_bag(out / 'bag')
    assert counts and all(v == 0 for v in counts.values())


def test_drive_mode_without_a_simulator_says_it_was_not_found(tmp_path):
    out = tmp_path / 'nosim'
    code, log = run_validator(out, 'drive:=true', 'duration:=1.0', 'startup_timeout:=1.0',
                              timeout=60)
    assert code == 2 and 'simulator not found: no service /reset' in log
    assert 'Traceback' not in log


def snapshot(directory):
    """Every file and directory under ``directory``, with the bytes of each file."""
    return {str(p.relative_to(directory)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(directory.rglob('*'))}


def test_a_rerun_into_the_same_output_dir_refuses_before_writing_anything(tmp_path):
    out = tmp_path / 'run'
    code, log = run_validator(out, 'duration:=1.0', 'startup_timeout:=1.0', timeout=60)
    assert code == 2, log
    assert (out / 'report.json').is_file() and (out / 'bag' / 'metadata.yaml').is_file()
    (out / 'report.png').write_bytes(b'\x89PNG an earlier figure')
    before = snapshot(out)
    for params in ((), ('drive:=true', 'duration:=1.0'), ('write_bag:=false',),
                   ('write_bag:=false', 'write_figure:=false'), ('duration:=-1.0',)):
        code, log = run_validator(out, 'startup_timeout:=1.0', *params, timeout=60)
        assert code == 2, log
        assert 'Traceback' not in log
        assert ('already holds report.json, report.png, bag/ from an earlier run: not '
                'overwriting' in log) or 'parameter duration must be' in log, log
        assert snapshot(out) == before, params  # byte for byte, and nothing added


def test_an_output_dir_that_cannot_be_created_gives_one_line_and_writes_nothing(tmp_path):
    (tmp_path / 'file').write_text('not a directory')
    code, log = run_validator(tmp_path / 'file' / 'out', timeout=60)
    assert code == 2 and 'Traceback' not in log
    assert f'output_dir {tmp_path / "file" / "out"}: cannot create (Not a directory)' in log
    assert snapshot(tmp_path) == {'file': b'not a directory'}
