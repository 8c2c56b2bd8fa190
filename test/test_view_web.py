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

"""``transelevator view --web``: the web viewer served on loopback, gone with the view."""

import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import psutil

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.tools.output_formats import write_mcap_file
from transelevator_ros.tools.simulate import constant_schedule, run

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def wait_for_line(path: Path, text: str, process, timeout: float = 120.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        log = path.read_text(errors='replace')
        if text in log:
            return log
        assert process.poll() is None, f'the view exited {process.returncode}: {log}'
        time.sleep(0.2)
    raise AssertionError(f'no {text!r} within {timeout} s: {path.read_text()}')


def test_a_replay_on_the_web_viewer_serves_on_loopback_until_stopped(tmp_path):
    model = TranselevatorModel()
    result = run(model, constant_schedule((14.0, 10.0, 4.0)), 0.5, 1e-3, output_rate=100.0)
    write_mcap_file(tmp_path / 'run.mcap', result, model)
    web, grpc = free_port(), free_port()
    log = tmp_path / 'view.log'
    with open(log, 'w') as out:
        view = subprocess.Popen(
            [sys.executable, '-m', 'transelevator_ros.tools.cli', 'view', 'run.mcap', '--web',
             '--web-port', str(web), '--grpc-port', str(grpc)], cwd=tmp_path, env=ENV,
            stdout=out, stderr=subprocess.STDOUT)
    try:
        text = wait_for_line(log, 'keeps serving until Ctrl-C', view)
        assert f'view: web viewer on http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F' \
               f'127.0.0.1%3A{grpc}%2Fproxy' in text
        assert f'{2 * result.times.size + 1} messages of 3 topics' in text
        page = urllib.request.urlopen(f'http://127.0.0.1:{web}/', timeout=30).read()
        assert b'<html' in page.lower()
        servers = psutil.Process(view.pid).children(recursive=True)
        assert servers, 'no viewer process'
        listening = {c.laddr for s in servers for c in s.net_connections(kind='tcp')
                     if c.status == psutil.CONN_LISTEN}
        assert {(a.ip, a.port) for a in listening} >= {('127.0.0.1', web),
                                                       ('127.0.0.1', grpc)}
        assert all(a.ip == '127.0.0.1' for a in listening), listening
        view.send_signal(signal.SIGTERM)
        assert view.wait(timeout=60) == 0
        gone, alive = psutil.wait_procs(servers, timeout=30)
        assert alive == [], 'the web viewer outlived the view'
    finally:
        if view.poll() is None:
            view.kill()
            view.wait()
