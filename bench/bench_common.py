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
Helpers shared by the node benchmarks: DDS isolation, child node processes, a baseline tree.

A baseline is another commit of this repository (``git archive`` into a temporary directory),
run from its own source tree in the same run as the working tree, so that a ratio compares
two codes on the same machine at the same load.
"""

import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))   # this tree's package, not an installed one


def isolate() -> int:
    """
    Take a domain ID and localhost-only discovery for this process and its children.

    The ID comes from the tests' allocator (:mod:`transelevator_ros.testing.domains`: an
    ``flock`` per ID, held while this process lives), so a benchmark never shares a domain with
    a test run or another benchmark.
    """
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # before numpy (the profile lookup)
    from transelevator_ros.testing.domains import allocate_domain_id, isolation_overrides
    domain = allocate_domain_id()
    for name, value in isolation_overrides(domain).items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    return domain


def export_tree(ref: str) -> Path:
    """Extract commit ``ref`` of this repository into a temporary directory; return it."""
    target = Path(tempfile.mkdtemp(prefix='transelevator_baseline_'))
    archive = subprocess.run(['git', 'archive', ref], cwd=ROOT, capture_output=True,
                             check=True).stdout
    subprocess.run(['tar', '-x', '-C', str(target)], input=archive, check=True)
    return target


def start_node(module: str, ros_args=(), args=(), tree: Path = ROOT) -> subprocess.Popen:
    """Start ``python -m transelevator_ros.nodes.<module>`` from source ``tree``."""
    env = dict(os.environ, PYTHONUNBUFFERED='1', PYTHONPATH=str(tree))
    command = [sys.executable, '-m', f'transelevator_ros.nodes.{module}', *args]
    if ros_args:
        command += ['--ros-args', *ros_args]
    return subprocess.Popen(command, env=env, cwd=str(tree), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def stop(process: subprocess.Popen) -> int:
    """SIGINT the child, wait, return its status (killed after 20 s)."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    return process.returncode


def cpu_seconds(process) -> float:
    """User + system CPU seconds of a psutil.Process."""
    times = process.cpu_times()
    return times.user + times.system


def spread(values) -> str:
    """Return 'median [min, max]' of a list of numbers."""
    values = list(values)
    if not values:
        return 'n/a'
    return (f'{statistics.median(values):.4g} [{min(values):.4g}, {max(values):.4g}]'
            if len(values) > 1 else f'{values[0]:.4g}')
