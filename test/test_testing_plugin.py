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
The public testing API itself: the plugin loads lazily, the fixture always cleans up.

Inner pytest runs (subprocesses in a scratch directory) play the user's test session: they
see the plugin through its ``pytest11`` entry point, as any pytest run of the environment.
"""

import json
import os
from pathlib import Path
import subprocess
import sys
import textwrap

import psutil
import pytest
from rclpy.node import Node
from ros_helpers import ros_context

from transelevator_ros.testing import WaitTimeout
from transelevator_ros.testing.domains import allocate_domain_id, LOCK_DIR, release_domain_id

PLUGIN_FILES = {'transelevator_ros', 'transelevator_ros.testing',
                'transelevator_ros.testing.plugin'}


def inner_pytest(directory: Path, *args: str, timeout: float = 300.0, env=None):
    """Run pytest in ``directory`` (no ini file here); ``env``: changes (None removes)."""
    changes = dict(env or {}, PYTEST_ADDOPTS=None)
    env = {k: v for k, v in dict(os.environ, **changes).items() if v is not None}
    return subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', '-q',
                           *args], cwd=directory, env=env, capture_output=True, text=True,
                          timeout=timeout)


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists (a zombie does not count)."""
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


PROBE = """
import json, os, sys

def test_record_what_is_loaded(pytestconfig):
    plugins = sorted(name for name, plugin in pytestconfig.pluginmanager.list_name_plugin()
                     if plugin is not None)
    with open(os.environ['PROBE_OUT'], 'w') as out:
        json.dump({'modules': sorted(sys.modules), 'environ': dict(os.environ),
                   'plugins': plugins}, out)
"""


def probe_runs(tmp_path):
    """Record modules, environment and plugins of a pytest run with and without the plugin."""
    (tmp_path / 'test_probe.py').write_text(PROBE)
    runs = {}
    for name, args in (('with', ()), ('without', ('-p', 'no:transelevator_ros'))):
        env = {'PROBE_OUT': str(tmp_path / f'{name}.json'), 'OPENBLAS_NUM_THREADS': None}
        result = inner_pytest(tmp_path, *args, env=env)
        assert result.returncode == 0, result.stdout + result.stderr
        runs[name] = json.loads((tmp_path / f'{name}.json').read_text())
    return runs['with'], runs['without']


def test_the_plugin_loads_in_any_pytest_run_and_imports_nothing_until_used(tmp_path):
    loaded, blocked = probe_runs(tmp_path)
    assert 'transelevator_ros' in loaded['plugins']
    assert 'transelevator_ros' not in blocked['plugins']
    added = set(loaded['modules']) - set(blocked['modules'])
    assert added <= PLUGIN_FILES, f'the plugin imported {sorted(added - PLUGIN_FILES)}'
    assert 'rclpy' not in loaded['modules'] and 'numpy' not in added


def test_the_plugin_leaves_the_environment_of_other_test_runs_alone(tmp_path):
    loaded, blocked = probe_runs(tmp_path)
    changed = {name for name in set(loaded['environ']) | set(blocked['environ'])
               if name != 'PROBE_OUT'
               and loaded['environ'].get(name) != blocked['environ'].get(name)}
    assert not changed, changed


def test_the_fixtures_and_the_marker_are_documented_to_pytest(tmp_path):
    result = inner_pytest(tmp_path, '--fixtures')
    for name in ('transelevator_sim', 'transelevator_sim_factory', 'ros_domain'):
        assert f'{name} -- ' in result.stdout or f'{name}\n' in result.stdout, name
    assert 'transelevator_sim(parameters=None' in inner_pytest(tmp_path, '--markers').stdout


FAILING = """
import pytest

@pytest.mark.transelevator_sim({'lockstep': True})
def test_fails_midway(transelevator_sim):
    with open('sim.pid', 'w') as out:
        out.write(str(transelevator_sim.process.pid))
    transelevator_sim.step((0.0, 0.0, 5.0))
    assert transelevator_sim.latest_position[2] < 0.0, 'this test fails on purpose'

def test_interrupted_by_an_error(transelevator_sim_factory):
    sim = transelevator_sim_factory({'lockstep': True})
    with open('sim2.pid', 'w') as out:
        out.write(str(sim.process.pid))
    raise RuntimeError('an error in the test')
"""


def test_the_fixture_stops_the_sim_when_the_test_fails(tmp_path):
    (tmp_path / 'test_failing.py').write_text(FAILING)
    result = inner_pytest(tmp_path, f'--basetemp={tmp_path / "inner"}')
    assert '2 failed' in result.stdout, result.stdout + result.stderr
    assert 'this test fails on purpose' in result.stdout
    for name in ('sim.pid', 'sim2.pid'):
        pid = int((tmp_path / name).read_text())
        assert not alive(pid), f'sim_node {pid} outlived its failed test'
    leftovers = [p for p in psutil.process_iter(['cmdline'])
                 if str(tmp_path) in ' '.join(p.info['cmdline'] or ())]
    assert not leftovers, leftovers


@pytest.mark.transelevator_sim({'lockstep': True}, wall_timeout=3.0)
def test_a_stuck_lockstep_wait_fails_with_what_it_waited_for(transelevator_sim):
    sim = transelevator_sim
    with pytest.raises(WaitTimeout, match=r'no new sample for 3 s of wall time \(lockstep: '
                                          r'nothing moved the horizon\?\); latest sample at '
                                          r'simulated time 0 s'):
        sim.wait_for(lambda: sim.latest_position[2] > 0.1, sim_timeout=1.0,
                     message='the fork out')
    with ros_context() as context:
        stranger = Node('stranger', context=context)
        with pytest.raises(ValueError, match='context=sim.context'):
            sim.add_node(stranger)
        stranger.destroy_node()


@pytest.mark.transelevator_sim({'command_timeout': 0.0})
def test_a_paced_wait_fails_when_simulated_time_runs_out(transelevator_sim):
    sim = transelevator_sim
    start = sim.time
    with pytest.raises(WaitTimeout, match='the fork out: still false at simulated time'):
        sim.wait_for(lambda: sim.latest_position[2] > 0.1, sim_timeout=0.3,
                     message='the fork out')
    assert start + 0.3 < sim.time <= start + 0.3 + 0.011, 'it gave up at the first sample after'
    with pytest.raises(ValueError, match='needs a sim started with lockstep: true'):
        sim.step()


def test_domain_ids_are_exclusive_across_processes_and_fresh_within_one(monkeypatch):
    from transelevator_ros.testing import domains
    # as in a process that has handed out none yet: a long suite hands out all 101 in turn,
    # after which the rule (IDs not handed out yet first) has nothing fresh left to prefer
    monkeypatch.setattr(domains, '_handed_out', set())
    mine = allocate_domain_id()
    other = allocate_domain_id()
    assert other != mine
    release_domain_id(other)
    third = allocate_domain_id()
    assert third not in (mine, other), 'an ID not handed out yet comes first'
    release_domain_id(third)
    script = textwrap.dedent(f"""
        import fcntl
        from transelevator_ros.testing.domains import allocate_domain_id
        handle = open({str(LOCK_DIR / f'{mine}.lock')!r}, 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            print('locked')
        except OSError:
            print('held', allocate_domain_id())
    """)
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()
    assert out[0] == 'held' and int(out[1]) != mine, 'another process cannot take it'
    release_domain_id(mine)


def test_a_started_process_is_always_reaped_with_its_group(transelevator_sim_factory):
    sim = transelevator_sim_factory({'lockstep': True})
    pid = sim.process.pid
    sim.process.suspend()  # a stopped process still stops (SIGCONT comes with the SIGINT)
    assert sim.stop() == 0
    assert not alive(pid) and not sim.process.group_alive()
