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

"""Executors and the spin loop shared by the package's node executables."""

from typing import Iterable, List, Optional, Sequence

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

EXECUTORS = ('single', 'events')
"""Executors a node's ``main`` can spin: ``single`` (SingleThreadedExecutor, the default) or
``events`` (rclpy.experimental.EventsExecutor)."""


def make_executor(kind: str, context=None):
    """Return an executor of ``kind`` (:data:`EXECUTORS`) on ``context``."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(nodes: Iterable[Node], executor) -> None:
    """
    Spin ``executor`` with ``nodes`` until their context shuts down (SIGINT, SIGTERM).

    A loop of ``spin_once`` rather than ``executor.spin()``: the Jazzy EventsExecutor's
    ``spin()`` does not return when the context is shut down by a signal.  An error raised
    by a callback racing the shutdown (a publish on the invalidated context) ends the loop
    quietly; any other error propagates.
    """
    nodes = list(nodes)
    for node in nodes:
        executor.add_node(node)
    context = nodes[0].context
    while context.ok():
        try:
            executor.spin_once(timeout_sec=0.25)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception:
            if context.ok():
                raise
            return


def non_ros_arguments(args: Optional[Sequence[str]], argv: Sequence[str]) -> List[str]:
    """Return the program's own arguments (without argv[0] and without --ros-args ...)."""
    return remove_ros_args(list(argv if args is None else args))[1:]


def params_files(args: Sequence[str]) -> List[str]:
    """Return the ``--params-file`` paths among ROS arguments (to say what machine runs)."""
    files = []
    inside = False
    args = list(args)
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg == '--params-file' and i + 1 < len(args):
            files.append(args[i + 1])
    return files
