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
The launch files' exit behaviour, through their event handlers with launch absent.

``launch`` is not on PyPI: each launch file is executed here against stand-in modules that
record what it builds; its ``OnProcessExit`` handlers are then called with process-exit
events.  A handler that raises makes launch (Jazzy ``LaunchService.run``) return 1; that
part was checked by hand with launch and launch_ros built from source (docs/exit-codes.md).
"""

import importlib.util
from pathlib import Path
import sys
import types

import pytest

from transelevator_ros.core.exit_codes import (EXIT_CODES, LaunchFailure, meaning,
                                               result_failure, service_failure)

ROOT = Path(__file__).resolve().parent.parent


class Recorded:
    """Any launch class: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def fake_modules():
    """Return stand-ins for the modules the launch files import."""
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction',
                           'RegisterEventHandler'],
        'launch.conditions': ['IfCondition'],
        'launch.event_handlers': ['OnProcessExit'],
        'launch.events': ['Shutdown'],
        'launch.substitutions': ['LaunchConfiguration'],
        'launch_ros': [], 'launch_ros.actions': ['Node'],
        'launch_ros.parameter_descriptions': ['ParameterValue'],
    }
    modules = {}
    for module, classes in names.items():
        fake = types.ModuleType(module)
        for name in classes:
            setattr(fake, name, type(name, (Recorded,), {}))
        modules[module] = fake
    index = types.ModuleType('ament_index_python.packages')
    index.get_package_share_directory = lambda package: str(ROOT)
    index.get_package_prefix = lambda package: str(ROOT)
    index.PackageNotFoundError = LookupError
    modules['ament_index_python'] = types.ModuleType('ament_index_python')
    modules['ament_index_python.packages'] = index
    return modules


@pytest.fixture
def load(monkeypatch):
    for name, module in fake_modules().items():
        monkeypatch.setitem(sys.modules, name, module)

    def load_file(name):
        spec = importlib.util.spec_from_file_location(name.replace('.', '_'),
                                                      ROOT / 'launch' / name)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    return load_file


class Event:
    def __init__(self, returncode):
        self.returncode = returncode


class Context:
    def __init__(self, is_shutdown=False):
        self.is_shutdown = is_shutdown


def handlers(entities):
    """Return {executable: on_exit} of the OnProcessExit handlers among ``entities``."""
    found = {}
    for entity in entities:
        if type(entity).__name__ == 'RegisterEventHandler':
            handler = entity.args[0]
            found[handler.kwargs['target_action'].kwargs['executable']] = \
                handler.kwargs['on_exit']
    return found


def validate_handlers(load):
    description = load('validate.launch.py').generate_launch_description()
    return handlers(description.args[0])


def test_validate_launch_fails_when_the_validator_fails_and_shuts_down_when_it_succeeds(load):
    on_exit = validate_handlers(load)
    for code in (1, 2, 3, -9):
        with pytest.raises(LaunchFailure, match='validator_node'):
            on_exit['validator_node'](Event(code), Context())
    with pytest.raises(LaunchFailure, match=r'status 3 \(interrupted'):
        on_exit['validator_node'](Event(3), Context(is_shutdown=True))
    actions = on_exit['validator_node'](Event(0), Context())
    assert [type(a).__name__ for a in actions] == ['EmitEvent']
    assert type(actions[0].kwargs['event']).__name__ == 'Shutdown'


def test_validate_launch_fails_when_the_simulator_ends_before_the_validator(load):
    on_exit = validate_handlers(load)
    for code in (0, 1, -11):
        with pytest.raises(LaunchFailure, match='before the validator finished'):
            on_exit['sim_node'](Event(code), Context())
    assert on_exit['sim_node'](Event(-2), Context(is_shutdown=True)) is None


def test_validate_launch_lets_the_simulator_go_after_the_validator_succeeded(load):
    on_exit = validate_handlers(load)
    on_exit['validator_node'](Event(0), Context())
    assert on_exit['sim_node'](Event(0), Context(is_shutdown=True)) is None
    assert on_exit['sim_node'](Event(0), Context()) is None, 'its work was done'


def test_sim_launch_fails_when_sim_node_exits_non_zero_before_a_shutdown(load):
    module = load('sim.launch.py')
    config = {'namespace': '', 'use_sim_time': 'true', 'robot_state_publisher': 'false',
              'rviz': 'false'}
    module.LaunchConfiguration = lambda name: types.SimpleNamespace(
        perform=lambda context: config[name])
    module.truthy = lambda context, name: config[name] == 'true'
    entities = module.crane_nodes(object())
    on_exit = handlers(entities)['sim_node']
    with pytest.raises(LaunchFailure, match=r'sim_node exited with status 1 \(cannot start'):
        on_exit(Event(1), Context())
    assert on_exit(Event(0), Context()) is None
    assert on_exit(Event(1), Context(is_shutdown=True)) is None


def test_the_failure_messages_say_the_code_and_what_it_means():
    assert result_failure('validator_node', 0) is None
    assert result_failure('validator_node', 1) == (
        'validator_node exited with status 1 (scored, but rmse_y is above the set max_rmse_y)')
    assert result_failure('validator_node', -15) == 'validator_node was killed by signal 15'
    assert service_failure('sim_node', 1, shutting_down=True) is None
    assert service_failure('sim_node', 0, shutting_down=False, needed=True).endswith(
        'before the validator finished')
    assert meaning('validator_node', 7) == ''


def test_every_executable_has_its_codes_in_docs_exit_codes_md():
    text = (ROOT / 'docs' / 'exit-codes.md').read_text(encoding='utf-8')
    rows = {tuple(cell.strip() for cell in line.strip('|').split('|'))
            for line in text.splitlines() if line.startswith('|')}
    for executable, codes in EXIT_CODES.items():
        for code, what in codes:
            assert (f'`{executable}`', str(code), what) in rows, (executable, code)
