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

"""Shared helpers of the node tests: private rclpy contexts, spinning, node subprocesses."""

import contextlib
import os
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


@contextlib.contextmanager
def ros_context():
    """A private, initialised rclpy Context (shut down on exit)."""
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def spin_until(executor, predicate, timeout: float, step: float = 0.01) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` s pass; return it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return bool(predicate())


def spin_for(executor, duration: float, step: float = 0.01) -> None:
    """Spin ``executor`` for ``duration`` s of wall time."""
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(step, max(deadline - time.monotonic(), 0.0)))


def make_executor(context) -> SingleThreadedExecutor:
    """A SingleThreadedExecutor on ``context``."""
    return SingleThreadedExecutor(context=context)


def node_process(module: str, *ros_args: str, args=(), env=None, **popen) -> subprocess.Popen:
    """
    Start ``python -m transelevator_ros.<module>`` with ``--ros-args`` ``ros_args``.

    The child inherits this process's DDS isolation (ROS_DOMAIN_ID, localhost discovery).
    """
    command = [sys.executable, '-m', f'transelevator_ros.{module}', *args]
    if ros_args:
        command += ['--ros-args', *ros_args]
    child_env = dict(os.environ)
    child_env.setdefault('PYTHONUNBUFFERED', '1')
    if env:
        child_env.update(env)
    popen.setdefault('stdout', subprocess.PIPE)
    popen.setdefault('stderr', subprocess.PIPE)
    popen.setdefault('text', True)
    return subprocess.Popen(command, env=child_env, **popen)


def stop_process(process: subprocess.Popen, sig=signal.SIGINT, timeout: float = 15.0):
    """Send ``sig`` and wait; kill on timeout. Return (returncode, stdout, stderr)."""
    if process.poll() is None:
        process.send_signal(sig)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return process.returncode, out, err
