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

"""ROS 2 nodes: thin adapters of messages, parameters, timers and services onto the core."""

import os as _os

# The model's matrices are at most 13x13: BLAS threads only add contention.  On this 2-core
# machine under load a threaded OpenBLAS took 8 ms for a 5x5 expm that takes 27 us on one
# thread.  Set here, in the packages of the executables, before any of their modules imports
# numpy; not in the package root, which the pytest plugin (transelevator_ros.testing) imports
# in every pytest run of the environment.  An explicit user setting wins.
_os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import signal as _signal  # noqa: E402,I100
import sys as _sys  # noqa: E402

EXECUTABLES = ('sim_node', 'validator_node', 'observer_node', 'controller_node',
               'storage_cycle', 'fleet_node')
"""The node executables (console scripts) of the package."""


def _stopped_while_starting(signum, frame):
    raise SystemExit(0)  # nothing started yet: end quietly, not with an import traceback


def end_quiet_start() -> None:
    """Give SIGINT back its KeyboardInterrupt once an executable's ``main`` runs."""
    if _signal.getsignal(_signal.SIGINT) is _stopped_while_starting:
        _signal.signal(_signal.SIGINT, _signal.default_int_handler)


# A launch shutdown (or Ctrl-C) while an executable is still importing numpy, scipy, rclpy:
# a KeyboardInterrupt traceback of the import chain, before main() could catch anything.
# Only in the executables' own processes (never in an importing test run).
if _os.path.basename(_sys.argv[0]) in EXECUTABLES and \
        _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
    _signal.signal(_signal.SIGINT, _stopped_while_starting)
