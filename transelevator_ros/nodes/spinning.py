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

"""Executors, the spin loop and the ``main`` shared by the package's node executables."""

import signal
import sys
from typing import Callable, Iterable, List, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from . import end_quiet_start
from .parameter_check import applying_files, refuse_unknown
from .sim_parameters import StartupError
from ..core.parameter_names import ros_parameter_arguments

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
    return ros_parameter_arguments(args)[0]


def run(program: str, logger_name: str, usage: Callable[[], str], args, build: Callable,
        executor_kind: str = 'single') -> int:
    """
    Run a node executable until SIGINT/SIGTERM: status 0; 1 if it cannot start; 2 bad usage.

    Own options: ``-h/--help`` and ``--executor {single,events}`` (default ``executor_kind``).
    Every node built is checked for parameters no one knows (:mod:`.parameter_check`: exit 1,
    one line) and a params file of which no section applies to them is said (one WARN).  A
    signal during start-up or teardown ends the process quietly (no traceback).
    :param build: ``build(params_files) -> (nodes, start, stop)``, called after
        ``rclpy.init``; may raise :class:`StartupError`; ``start()`` (or None) runs before
        spinning (log the start line there: after the checks), ``stop()`` (or None) after,
        before the nodes are destroyed
    """
    try:
        return _run(program, logger_name, usage, args, build, executor_kind)
    except KeyboardInterrupt:  # SIGINT before rclpy's handlers or after they are gone
        return 0


def _run(program: str, logger_name: str, usage: Callable[[], str], args, build: Callable,
         executor_kind: str) -> int:
    end_quiet_start()
    argv = sys.argv if args is None else args
    try:
        own = non_ros_arguments(args, sys.argv)
    except Exception as exc:  # noqa: B902  an RCLError (below): the ROS arguments are parsed
        return _fatal(logger_name, exc)
    if any(a in ('-h', '--help') for a in own):
        print(usage())
        return 0
    if own:
        if len(own) == 2 and own[0] == '--executor' and own[1] in EXECUTORS:
            executor_kind = own[1]
        else:
            print(f'{program}: unknown arguments {own}\n{usage()}', file=sys.stderr)
            return 2
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    except Exception as exc:  # noqa: B902  rcl reports a malformed --params-file here as an
        # RCLError, which rclpy exports under no public name (only rclpy.impl internals)
        return _fatal(logger_name, exc)
    nodes, stop, status = [], None, 0
    try:
        files = params_files(argv)
        nodes, start, stop = build(files)
        refuse_unknown(nodes, argv)
        applying_files(nodes, files)
        if start is not None:
            start()
        spin(nodes, make_executor(executor_kind))
    except StartupError as exc:
        rclpy.logging.get_logger(logger_name).fatal(f'cannot start: {exc}')
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        quiet_teardown(stop, nodes)
    return status


def quiet_teardown(stop: Optional[Callable], nodes: Sequence[Node]) -> None:
    """
    Stop, destroy the nodes and shut rclpy down with SIGINT/SIGTERM ignored meanwhile.

    A launch shutdown (or a Ctrl-C in a terminal, which signals the whole process group
    besides launch's own SIGINT) can deliver a second signal while the nodes are being
    destroyed: a KeyboardInterrupt traceback instead of a clean end.
    """
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if stop is not None:
            stop()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)


def _fatal(logger_name: str, exc: Exception) -> int:
    detail = ' '.join(str(exc).split())
    print(f'[FATAL] [{logger_name}]: cannot start: {detail}', file=sys.stderr)
    return 1
