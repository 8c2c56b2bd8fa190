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
Screenshot a web page in headless Chromium after it has run for a while (the view's check).

``python scripts/view_screenshot.py URL OUT.png [--wait S] [--size 1600x900]``: Chromium
(``chromium`` on PATH, or ``--browser``) renders WebGL in software (SwiftShader), runs the
page for ``--wait`` s of wall time (the Rerun web viewer compiles its Wasm and streams the
data first) and writes a PNG.  It talks to the browser over the DevTools protocol on a pipe
(``--remote-debugging-pipe``: no port, standard library only).  Not part of the test suite:
docs/visualization.md says when and how to run it.
"""

import argparse
import base64
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
         '--disable-component-update', '--disable-sync', '--no-first-run',
         '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--hide-scrollbars',
         '--remote-debugging-pipe']


class DevTools:
    """The DevTools protocol over Chromium's pipe: NUL-terminated JSON messages."""

    def __init__(self, to_browser, from_browser):
        self.to_browser, self.from_browser = to_browser, from_browser
        self.next_id = 0
        self.buffer = b''

    def call(self, method: str, params=None, session=None, timeout: float = 60.0):
        """Send one command; return its result (events before it are dropped)."""
        self.next_id += 1
        message = {'id': self.next_id, 'method': method, 'params': params or {}}
        if session:
            message['sessionId'] = session
        os.write(self.to_browser, json.dumps(message).encode() + b'\0')
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while b'\0' not in self.buffer:
                chunk = os.read(self.from_browser, 1 << 20)
                if not chunk:
                    raise RuntimeError(f'the browser closed its pipe during {method}')
                self.buffer += chunk
            raw, self.buffer = self.buffer.split(b'\0', 1)
            reply = json.loads(raw)
            if reply.get('id') == self.next_id:
                if 'error' in reply:
                    raise RuntimeError(f'{method}: {reply["error"]}')
                return reply['result']
        raise RuntimeError(f'no answer to {method} within {timeout} s')


def screenshot(url: str, out: Path, wait: float, size: str, browser: str) -> int:
    """Open ``url``, let it run ``wait`` s, write the PNG; return its size in bytes."""
    width, height = (int(v) for v in size.split('x'))
    to_read, to_browser = os.pipe()      # the browser reads commands on fd 3
    from_browser, to_write = os.pipe()   # and writes answers on fd 4
    profile = tempfile.mkdtemp(prefix='view_screenshot_')

    def fds():
        os.dup2(to_read, 3)
        os.dup2(to_write, 4)
    child = subprocess.Popen(
        [browser, *FLAGS, f'--window-size={width},{height}', f'--user-data-dir={profile}',
         'about:blank'], preexec_fn=fds, pass_fds=(3, 4),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(to_read)
    os.close(to_write)
    try:
        tools = DevTools(to_browser, from_browser)
        target = tools.call('Target.createTarget', {'url': url})['targetId']
        session = tools.call('Target.attachToTarget', {'targetId': target,
                                                       'flatten': True})['sessionId']
        time.sleep(wait)
        png = tools.call('Page.captureScreenshot', {'format': 'png'}, session)['data']
        data = base64.b64decode(png)
        out.write_bytes(data)
        return len(data)
    finally:
        child.terminate()
        child.wait(timeout=30)


def main(argv=None) -> int:
    """Take the screenshot; 0 when written, 2 on an error (one line)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('url')
    parser.add_argument('out', type=Path)
    parser.add_argument('--wait', type=float, default=30.0, help='s before the shot (30)')
    parser.add_argument('--size', default='1600x900', help='WIDTHxHEIGHT (1600x900)')
    parser.add_argument('--browser', default='chromium')
    args = parser.parse_args(argv)
    try:
        size = screenshot(args.url, args.out, args.wait, args.size, args.browser)
    except (OSError, RuntimeError, ValueError) as exc:
        parser.exit(2, f'view_screenshot: error: {exc}\n')
    print(f'view_screenshot: {args.out} ({size} bytes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
