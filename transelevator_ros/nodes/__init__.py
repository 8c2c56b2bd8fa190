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
