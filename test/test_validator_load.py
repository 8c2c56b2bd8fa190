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
The drive-mode score does not depend on the machine's load.

The same lockstep drive of a PRBS schedule runs twice, once as it comes and once beside two
busy loops (one per core of a 2-core machine): the simulator advances only as far as the
validator's stamped schedule allows, the validator integrates the applied record and the
stamped outputs, so both runs record the same samples and score the same e_y.
"""

import subprocess
import sys

import numpy as np
import pytest
from ros_helpers import stop_process
from validator_helpers import (by_stamp, prbs_csv, read_bag, read_report, run_validator,
                               start_sim)

BUSY = 'while True: pass'


def drive(out, inputs):
    sim = start_sim()
    try:
        code, log = run_validator(out, 'drive:=true', 'duration:=2.0', f'inputs:={inputs}',
                                  'write_figure:=false')
    finally:
        stop_process(sim)
    assert code == 0, log
    report = read_report(out)
    messages, _ = read_bag(out / 'bag')
    t0, end = report['window']['t0_ns'], report['window']['end_ns']
    pots = by_stamp(messages, '/pot_voltages', t0, end,
                    lambda m: (m.vector.x, m.vector.z, m.vector.y))
    return report, pots


def test_the_same_drive_scores_the_same_e_y_with_and_without_two_busy_loops(tmp_path):
    inputs = prbs_csv(tmp_path / 'prbs.csv', 2.0, seed=11)
    quiet, quiet_pots = drive(tmp_path / 'quiet', inputs)
    loops = [subprocess.Popen([sys.executable, '-c', BUSY]) for _ in range(2)]
    try:
        loaded, loaded_pots = drive(tmp_path / 'loaded', inputs)
        assert all(loop.poll() is None for loop in loops), 'the load ran throughout'
    finally:
        for loop in loops:
            loop.kill()
            loop.wait(timeout=30)
    assert loaded['rmse_y'] == pytest.approx(quiet['rmse_y'], rel=0, abs=1e-6)
    assert loaded['rmse_u'] == pytest.approx(quiet['rmse_u'], rel=0, abs=1e-6)
    assert sorted(quiet_pots) == sorted(loaded_pots) == list(range(201))
    difference = np.array([np.subtract(quiet_pots[k], loaded_pots[k]) for k in range(201)])
    assert np.max(np.abs(difference)) == 0.0, 'the same samples, bit for bit'
    for report in (quiet, loaded):
        assert report['messages']['/pot_voltages']['lost'] == 0
        assert report['drive']['protocol'] == 'lockstep'
