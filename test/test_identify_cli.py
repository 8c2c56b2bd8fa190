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

"""The offline loop end to end: excite, simulate a rig, identify; and bad recordings."""

import json
import os
from pathlib import Path
import subprocess
import sys

from ident_helpers import perturbed_params
import numpy as np
import pytest
from test_recording_io import sim_recording, write_bag

from transelevator_ros.core.identifiability import combination_value
from transelevator_ros.core.params import AXES
from transelevator_ros.core.settings import load_params_file
from transelevator_ros.tools.identify_report import params_yaml


ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
"""The subprocesses run this source tree, not an installed copy."""


def cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.cli', *args],
                          capture_output=True, text=True, cwd=cwd, env=ENV, timeout=600)


def test_excite_simulate_identify_recovers_the_rigs_combinations(tmp_path):
    rig = perturbed_params(11)
    (tmp_path / 'rig.yaml').write_text(params_yaml(rig, 'a rig 30 % off Table 1'))
    steps = [
        ('excite', '--duration', '30', '--seed', '1', '--output', 's.csv'),
        ('simulate', '--inputs', 's.csv', '--params', 'rig.yaml', '--duration', '30',
         '--output', 'rec.csv'),
        ('identify', '--data', 'rec.csv', '--output', 'fit.yaml', '--json', 'fit.json'),
    ]
    for args in steps:
        result = cli(*args, cwd=tmp_path)
        assert result.returncode == 0, (args[0], result.stderr)
    report = json.loads((tmp_path / 'fit.json').read_text())
    fitted, _, _ = load_params_file(tmp_path / 'fit.yaml')
    for k, name in enumerate(AXES):
        axis = report['axes'][name]
        names = {'R/L', 'km*kb*thmax/(qmax*m*L)', 'km*Vomax/(qmax*m*L)'}
        if name == 'z':
            names.add('Vomax/qmax')
        assert names <= set(axis['identifiable'])
        for combination in axis['combinations'].values():
            truth = combination_value(combination['symbol'], rig, k)
            assert combination['estimate'] == pytest.approx(truth, rel=1e-3)
            assert combination_value(combination['symbol'], fitted, k) == pytest.approx(
                truth, rel=1e-3)
    assert report['e_y_after']['e_y'] < 1e-4 < 0.01 < report['e_y_before']['e_y']
    assert (tmp_path / 'fit.png').stat().st_size > 10_000
    assert 'R/L' in cli('identify', '--data', 'rec.csv', '--output', 'again.yaml',
                        '--figure', 'none', cwd=tmp_path).stdout
    assert not (tmp_path / 'again.png').exists()
    # the identified file is a params file the other tools take
    for args in (('simulate', '--params', 'fit.yaml', '--duration', '0.1', '--output',
                  'check.csv'), ('analyze', '--params', 'fit.yaml')):
        result = cli(*args, cwd=tmp_path)
        assert result.returncode == 0, (args[0], result.stderr)
    # the same rig recorded as sim_node publishes (a bag, outputs at 100 Hz)
    for args in (('simulate', '--inputs', 's.csv', '--params', 'rig.yaml', '--duration', '30',
                  '--output-rate', '100', '--output', 'recbag'),
                 ('identify', '--data', 'recbag', '--output', 'fitb.yaml', '--json',
                  'fitb.json', '--figure', 'none')):
        result = cli(*args, cwd=tmp_path)
        assert result.returncode == 0, (args[0], result.stderr)
    report = json.loads((tmp_path / 'fitb.json').read_text())
    assert report['samples'] == 3001
    for k, name in enumerate(AXES):
        for combination in report['axes'][name]['combinations'].values():
            truth = combination_value(combination['symbol'], rig, k)
            assert combination['estimate'] == pytest.approx(truth, rel=1e-3)


def test_a_bag_of_applied_and_pot_voltages_is_identified(tmp_path):
    (us, uv), (ys, yv), _ = sim_recording(duration=8.0, every=1)
    write_bag(tmp_path / 'bag', us, uv, ys, yv)
    result = cli('identify', '--data', 'bag', '--output', 'fit.yaml', '--json', 'fit.json',
                 '--figure', 'none', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / 'fit.json').read_text())
    assert report['e_y_after']['e_y'] < 1e-6 and report['step'] == pytest.approx(1e-3)
    for combination in report['axes']['x']['combinations'].values():   # Table 1's
        assert combination['estimate'] == pytest.approx(combination['start'], rel=1e-6)


def write_csv(path, t, u, y, header='t,U1,U2,U3,Y1,Y2,Y3'):
    table = np.column_stack((t, u, y))
    np.savetxt(path, table, delimiter=',', header=header, comments='', fmt='%.17g')


def good_arrays(steps=3000):
    t = np.arange(steps) * 1e-3
    u = np.zeros((steps, 3))
    y = np.column_stack([0.5 + 0.1 * np.sin(t * (k + 1)) for k in range(3)])
    return t, u, y


@pytest.mark.parametrize('make, message', [
    (lambda p: write_csv(p, *good_arrays(), header='t,U1,U2,U3,Y1,Y2'), 'missing column'),
    (lambda p: p.write_text('t,U1,U2,U3,Y1,Y2,Y3\n0,0,0,0,1,1,1\n0.001,0,0,0,nan,1,1\n'),
     'not finite'),
    (lambda p: p.write_text('t,U1,U2,U3,Y1,Y2,Y3\n0,0,0,0,1,1,1\n0.002,0,0,0,1,1,1\n'
                            '0.001,0,0,0,1,1,1\n'), 'does not increase'),
    (lambda p: write_csv(p, *[a[:20] for a in good_arrays()]), 'too short'),
    (lambda p: write_csv(p, *good_arrays()[:2], np.full((3000, 3), 0.3)), 'never moved'),
    (lambda p: write_csv(p, good_arrays()[0], np.tile([0.0, 10.0, 0.0], (3000, 1)),
                         np.column_stack((0.5 + 0.1 * np.sin(np.arange(3000) / 300.0),
                                          np.minimum(np.arange(3000) / 30.0, 2.3),
                                          0.5 + 0.1 * np.cos(np.arange(3000) / 300.0)))),
     'saturated at a stop'),
], ids=['missing-column', 'nan', 'time-back', 'too-short', 'never-moved', 'saturated'])
def test_a_bad_csv_exits_2_with_one_line_and_writes_nothing(tmp_path, make, message):
    make(tmp_path / 'rec.csv')
    result = cli('identify', '--data', 'rec.csv', '--output', 'fit.yaml', '--json',
                 'fit.json', cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('identify: error:'), result.stderr
    assert message in lines[0]
    assert not any((tmp_path / n).exists() for n in ('fit.yaml', 'fit.json', 'fit.png'))


@pytest.mark.parametrize('args, message', [
    (('--fix', 'x.mass'), 'expected NAME=VALUE'),
    (('--fix', 'x.mas=3'), 'expected NAME=VALUE'),
    (('--fix', 'x.mass=-3'), 'x.mass'),
], ids=['no-value', 'unknown-name', 'impossible-value'])
def test_a_bad_fix_exits_2(tmp_path, args, message):
    write_csv(tmp_path / 'rec.csv', *good_arrays())
    result = cli('identify', '--data', 'rec.csv', '--output', 'fit.yaml', *args, cwd=tmp_path)
    assert result.returncode == 2 and message in result.stderr
    assert not (tmp_path / 'fit.yaml').exists()


def test_a_bag_without_the_topics_exits_2_naming_them(tmp_path):
    (us, uv), _, _ = sim_recording()
    write_bag(tmp_path / 'bag', us, uv, [], np.zeros((0, 3)))
    result = cli('identify', '--data', 'bag', '--output', 'fit.yaml', cwd=tmp_path)
    assert result.returncode == 2
    assert 'no messages on' in result.stderr or 'missing output' in result.stderr
    missing = cli('identify', '--data', 'nothing-here', '--output', 'fit.yaml', cwd=tmp_path)
    assert missing.returncode == 2 and 'no such file or bag directory' in missing.stderr
