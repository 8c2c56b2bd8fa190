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
Every node refuses an unknown parameter and warns of a params file meant for no one, alike.

The nodes' side of :mod:`transelevator_ros.core.parameter_names`: what a node was given is
rclpy's own record of it (every ``-p``, every applying params-file section and the
``parameter_overrides`` of the constructor); what it knows is what it declared.  A name
given to every node, from a ``-p`` or a wildcard (``/**``) section, may be meant for another
node: it is unknown only if no node of the process knows it (a ``-p``) or, for a wildcard
section shared between executables, no node of the package either.
"""

from typing import List, Sequence, Set

from rclpy.node import Node

from .sim_parameters import StartupError
from ..core.parameter_names import (ParamsFileError, read_sections, shared_names,
                                    unknown_message, unknown_names, unmatched_warning)


def given_names(node: Node) -> Set[str]:
    """Return the names ``node`` was given at its creation (rclpy's overrides)."""
    return set(getattr(node, '_parameter_overrides', {}) or {})


def declared_names(node: Node) -> Set[str]:
    """Return the names ``node`` declared."""
    return set(node.list_parameters([], 0).names)


def package_names() -> Set[str]:
    """Return the parameters of every node of the package (a shared ``/**`` file's names)."""
    from .controller_node import controller_table
    from .observer_node import observer_table
    from .sim_parameters import parameter_table
    from ..core.validator_config import PARAMETERS
    names = {entry.name for entry in parameter_table() + observer_table() + controller_table()}
    return names | set(PARAMETERS) | {'cranes', 'namespace_prefix'}


def unknown_in(node: Node, args: Sequence[str], process_known: Set[str] = None) -> List[str]:
    """Return the names given to ``node`` that neither it nor whom they may be for knows."""
    known = declared_names(node)
    wildcard, command_line = shared_names(args, node.get_fully_qualified_name())
    family = package_names() if wildcard else set()
    return unknown_names(given_names(node), known, process_known or known, family, wildcard,
                         command_line)


def refuse_unknown(nodes: Sequence[Node], args: Sequence[str]) -> None:
    """
    Refuse the first node of ``nodes`` given a parameter no one knows.

    :raises StartupError: ``unknown parameter(s) duraton (did you mean duration?)``
    """
    process_known: Set[str] = set()
    for node in nodes:
        process_known |= declared_names(node)
    for node in nodes:
        unknown = unknown_in(node, args, process_known)
        if unknown:
            where = f'{node.get_fully_qualified_name()}: ' if len(nodes) > 1 else ''
            raise StartupError(where + unknown_message(unknown, declared_names(node)))


def applying_files(nodes: Sequence[Node], files: Sequence[str], warn: bool = True
                   ) -> List[str]:
    """
    Return the params files (``--params-file`` paths) a section of which applies to ``nodes``.

    :param warn: log one WARN per other file (naming it, the nodes and the sections found)
    """
    names = [node.get_fully_qualified_name() for node in nodes]
    applying = []
    for path in files:
        try:
            sections = list(read_sections(path))
        except ParamsFileError:
            applying.append(path)  # rcl read it (the node exists): not ours to judge
            continue
        warning = unmatched_warning(path, sections, names)
        if warning is None:
            applying.append(path)
        elif warn:
            nodes[0].get_logger().warning(warning)
    return applying
