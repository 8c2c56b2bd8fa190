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
Unknown parameter names and params-file sections, said the same way by every node and tool.

No rclpy: the nodes (:mod:`transelevator_ros.nodes.parameter_check`) and the tools call
these.  A section of a ``--params-file`` applies to a node as rcl decides it: a key without
a leading ``/`` is taken from the root (``transelevator_sim`` is ``/transelevator_sim``, not
``/aisle2/transelevator_sim``), nested mappings name namespaces (``aisle2:
transelevator_sim:``), ``/*`` stands for one name and ``/**`` for any number (rclcpp's and
rclpy's wildcard rule).
"""

import difflib
from pathlib import Path
import re
from typing import Dict, Iterable, List, Optional, Sequence, Set, Tuple

import yaml

RCL_PARAMETERS = ('use_sim_time', 'start_type_description_service')
"""Parameters every rclpy node declares itself."""


class ParamsFileError(ValueError):
    """A params file that cannot be read as YAML node sections (one line, names the file)."""


def is_ignored(name: str) -> bool:
    """Return whether ``name`` is one rclpy or rcl handles itself (never unknown)."""
    return name in RCL_PARAMETERS or name.startswith('qos_overrides.')


def suggestion(name: str, known: Iterable[str]) -> Optional[str]:
    """Return the known name closest to ``name`` (difflib), or None when none is close."""
    close = difflib.get_close_matches(name, sorted(set(known)), n=1, cutoff=0.6)
    return close[0] if close else None


def unknown_message(unknown: Iterable[str], known: Iterable[str]) -> str:
    """
    Return the one line that refuses ``unknown`` names, each with the closest known one.

    ``unknown parameter(s) duraton (did you mean duration?), colour``.
    """
    known = sorted(set(known))
    parts = []
    for name in sorted(set(unknown)):
        close = suggestion(name, known)
        parts.append(f'{name} (did you mean {close}?)' if close else name)
    return 'unknown parameter(s) ' + ', '.join(parts)


def _pattern(key: str) -> 're.Pattern':
    name = key if key.startswith('/') else '/' + key
    out = ''
    i = 0
    while i < len(name):
        if name.startswith('/**', i):
            out += r'(/[^/]+)*'
            i += 3
        elif name.startswith('/*', i):
            out += r'/[^/]+'
            i += 2
        else:
            out += re.escape(name[i])
            i += 1
    return re.compile(out)


def section_applies(key: str, fqn: str) -> bool:
    """Return whether a params-file section ``key`` applies to the node named ``fqn``."""
    return _pattern(key).fullmatch(fqn) is not None


def is_wildcard(key: str) -> bool:
    """Return whether section ``key`` names nodes by a wildcard (shared by several nodes)."""
    return '*' in key


def _sections(tree, prefix: str, found: Dict[str, dict]) -> None:
    for key, value in tree.items():
        name = f'{prefix}/{key}' if prefix else str(key)
        if not isinstance(value, dict):
            continue
        if 'ros__parameters' in value:
            params = value['ros__parameters']
            found[name] = params if isinstance(params, dict) else {}
        else:
            _sections(value, name, found)


def _flatten(tree: dict, prefix: str = '') -> Set[str]:
    names = set()
    for key, value in tree.items():
        if isinstance(value, dict):
            names |= _flatten(value, f'{prefix}{key}.')
        else:
            names.add(f'{prefix}{key}')
    return names


def read_sections(path) -> Dict[str, Set[str]]:
    """
    Return the node sections of a params file: key (as written, namespaces joined) -> names.

    :raises ParamsFileError: unreadable, not UTF-8 text, not YAML or not a mapping
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except UnicodeDecodeError:
        raise ParamsFileError(f'parameter file {path}: not a text file (not UTF-8)') from None
    except OSError as exc:
        raise ParamsFileError(f'cannot read parameter file {path}: {exc.strerror}') from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ParamsFileError(f'parameter file {path}: not valid YAML') from None
    if not isinstance(tree, dict):
        raise ParamsFileError(f'parameter file {path}: top level must be a mapping of node '
                              'names')
    found: Dict[str, dict] = {}
    _sections(tree, '', found)
    return {key: _flatten(params) for key, params in found.items()}


def unmatched_warning(path, sections: Sequence[str], names: Sequence[str]) -> Optional[str]:
    """
    Return the WARN for a params file none of whose ``sections`` applies to ``names``.

    None when a section applies to one of the nodes named (full names).
    """
    if any(section_applies(key, fqn) for key in sections for fqn in names):
        return None
    listed = ', '.join(sections) if sections else 'none'
    nodes = ', '.join(names[:3]) + (f' (and {len(names) - 3} more)' if len(names) > 3 else '')
    return (f'parameter file {path}: no section applies to {nodes} (sections found: '
            f'{listed}); none of its values was used')


def ros_parameter_arguments(args: Sequence[str]) -> Tuple[List[str], Set[str]]:
    """
    Return the ``--params-file`` paths and the ``-p NAME:=VALUE`` names for every node.

    Only ROS arguments count (after ``--ros-args``, up to ``--``); a ``-p node:name:=v`` is
    for one node and not returned.
    """
    files, names = [], set()
    inside = False
    args = list(args)
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and i + 1 < len(args):
            if arg == '--params-file':
                files.append(args[i + 1])
            elif arg in ('-p', '--param') and ':=' in args[i + 1]:
                name = args[i + 1].split(':=', 1)[0]
                if ':' not in name:
                    names.add(name)
    return files, names


def shared_names(args: Sequence[str], fqn: str) -> Tuple[Set[str], Set[str]]:
    """
    Return the names given to every node: (from wildcard sections applying to ``fqn``, -p).

    A wildcard section (``/**``) is meant for several nodes, a ``-p`` for every node of the
    process: a name from them that this node does not know may be another node's.
    Unreadable files are skipped here (rcl refuses them before a node exists).
    """
    files, from_command_line = ros_parameter_arguments(args)
    from_wildcards: Set[str] = set()
    for path in files:
        try:
            sections = read_sections(path)
        except ParamsFileError:
            continue
        for key, names in sections.items():
            if is_wildcard(key) and section_applies(key, fqn):
                from_wildcards |= names
    return from_wildcards, from_command_line


def unknown_names(given: Iterable[str], known: Iterable[str], process_known: Iterable[str],
                  family: Iterable[str], wildcard: Iterable[str], command_line: Iterable[str]
                  ) -> List[str]:
    """
    Return the names given to a node that no one it may be meant for knows.

    :param given: every name the node was given (``-p``, params files, overrides)
    :param known: the node's own parameters
    :param process_known: the parameters of every node of the process (a ``-p`` goes to all)
    :param family: the parameters of every node of the package (a ``/**`` file is shared)
    :param wildcard: the names that came from a wildcard section
    :param command_line: the names of process-wide ``-p`` arguments
    """
    known, process_known = set(known), set(process_known)
    shared, wildcard, command_line = set(family) | process_known, set(wildcard), \
        set(command_line)
    return sorted(
        name for name in set(given)
        if name not in known and not is_ignored(name)
        and not (name in wildcard and name in shared)
        and not (name in command_line and name in process_known))
