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
``transelevator view``: the crane live or from a recording, in the Rerun viewer.

``transelevator view`` subscribes to every crane on the ROS graph (or those of
``--namespace``); ``transelevator view BAG_OR_MCAP`` replays a rosbag2 bag directory or an
MCAP file (the validator's bag, ``simulate``'s ``.mcap``).  What is shown is
:mod:`transelevator_ros.tools.view_scene`'s; where it goes: the native viewer (default), the
web viewer on this machine (``--web``: ``rerun --serve-web`` bound to 127.0.0.1), an
``.rrd`` file (``--save``, which ``rerun FILE.rrd`` opens), or several of these.  Needs the
``view`` extra (``pip install 'transelevator_ros[view]'``: rerun-sdk).
"""

import argparse
import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import time
from typing import Iterable, Optional, Sequence

from .view_scene import CraneScene, SHOWN_TYPES, split_topic
from ..core.settings import ConfigError, load_params_file
from ..testing.process import death_signal_hook

EXTRA = "pip install 'transelevator_ros[view]'"
APPLICATION = 'transelevator_ros'


class ViewError(RuntimeError):
    """A recording, a file or a viewer the view cannot use (one line, names it)."""


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``view``."""
    parser = argparse.ArgumentParser(
        prog='transelevator view',
        description='The crane in the Rerun viewer: live (every crane on the ROS graph, or '
        'those of --namespace) or replayed from a rosbag2 bag directory or MCAP file (the '
        "validator's bag, simulate's .mcap): the crane in 3D, the pot and applied voltages "
        'and joint states on simulated time, the /diagnostics statuses '
        '(docs/visualization.md). Needs the view extra: ' + EXTRA + '.')
    parser.add_argument('source', nargs='?', metavar='BAG_OR_MCAP',
                        help='replay this rosbag2 directory or .mcap file (default: live)')
    parser.add_argument('--namespace', action='append', metavar='NS',
                        help='only this crane (repeatable; default: every crane seen)')
    parser.add_argument('--params', metavar='FILE',
                        help="the simulator's params file, for the crane's geometry "
                        '(default: Table 1)')
    parser.add_argument('--save', metavar='OUT.rrd', type=Path,
                        help='also write the recording to this new file (never overwritten)')
    parser.add_argument('--web', action='store_true',
                        help='serve the web viewer on http://127.0.0.1:WEB_PORT instead of '
                        'opening the native viewer (a headless machine: a browser, or SSH '
                        'port forwarding of both ports)')
    parser.add_argument('--web-port', type=int, default=9090, help='default 9090')
    parser.add_argument('--grpc-port', type=int, default=9876,
                        help="the viewer's data port, default 9876")
    parser.add_argument('--no-viewer', action='store_true',
                        help='open no viewer (with --save)')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='live: stop after S seconds (default: at Ctrl-C)')
    return parser


def wanted_topic(topic: str, msgtype: str, namespaces: Optional[Sequence[str]]) -> bool:
    """Whether ``view`` shows ``topic``: a shown type, in a chosen namespace (diagnostics: any)."""
    if msgtype not in SHOWN_TYPES:
        return False
    if not namespaces or msgtype == 'diagnostic_msgs/msg/DiagnosticArray':
        return True
    return split_topic(topic)[0] in {n.strip('/') for n in namespaces}


def replay(scene: CraneScene, path, namespaces: Optional[Sequence[str]] = None) -> int:
    """
    Show every message of a bag directory or MCAP file in time order; return the count.

    :raises ViewError: not a bag rosbags can read, or no topic it could show
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    path = Path(path)
    if not path.exists():
        raise ViewError(f'{path}: no such bag directory or MCAP file')
    shown, unreadable = 0, 0
    try:
        with Reader(path) as reader:
            connections = [c for c in reader.connections
                           if wanted_topic(c.topic, c.msgtype, namespaces)]
            if not connections:
                found = sorted({f'{c.topic} ({c.msgtype})' for c in reader.connections})
                raise ViewError(f'{path}: no topic to show (of types {", ".join(SHOWN_TYPES)})'
                                f'; it has: {", ".join(found) or "none"}')
            for connection, _, raw in reader.messages(connections=connections):
                try:
                    message = typestore.deserialize_cdr(raw, connection.msgtype)
                except Exception:  # noqa: B902 (a corrupt message: counted, the rest shown)
                    unreadable += 1
                    continue
                shown += scene.take(connection.topic, connection.msgtype, message)
    except ReaderError as exc:
        raise ViewError(f'{path}: not a readable rosbag2 bag or MCAP file ({exc})') from None
    if unreadable:
        print(f'view: {path}: {unreadable} unreadable message(s) skipped', file=sys.stderr)
    return shown


def _rerun_binary() -> str:
    """
    Return the viewer executable: the wheel's own binary, else a ``rerun`` on PATH.

    Not the venv's ``bin/rerun``: a Python wrapper whose child would outlive a terminate.
    """
    import importlib.util
    spec = importlib.util.find_spec('rerun_cli')
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).parent / 'rerun'
        if binary.is_file():
            return str(binary)
    found = shutil.which('rerun')
    if found is None:
        raise ViewError(f'the rerun viewer binary is not installed ({EXTRA})')
    return found


def _free(port: int) -> None:
    with socket.socket() as probe:
        try:
            probe.bind(('127.0.0.1', port))
        except OSError:
            raise ViewError(f'127.0.0.1:{port} is in use (another view?): choose others with '
                            '--web-port and --grpc-port') from None


def _wait_for_port(port: int, child, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if child.poll() is not None:
            raise ViewError(f'the web viewer exited ({child.returncode}): is port {port} '
                            'taken? (--web-port, --grpc-port)')
        with socket.socket() as probe:
            if probe.connect_ex(('127.0.0.1', port)) == 0:
                return
        time.sleep(0.1)
    raise ViewError(f'the web viewer did not listen on 127.0.0.1:{port} within {timeout} s')


class Sinks:
    """Where the recording goes: the viewer, the web viewer, a file (made atomic)."""

    def __init__(self, args):
        self.save: Optional[Path] = args.save
        self.partial: Optional[Path] = None
        self.child = None
        self.args = args
        if self.save is not None:
            if self.save.exists():
                raise ViewError(f'{self.save} exists: not overwritten (choose a new name)')
            if not self.save.parent.is_dir():
                raise ViewError(f'{self.save.parent}: no such directory')
            self.partial = self.save.with_name(self.save.name + '.partial')

    def attach(self, stream) -> None:
        """Attach the sinks to ``stream`` (a viewer is started first, if one is wanted)."""
        import rerun as rr
        from .view_scene import blueprint
        sinks = []
        args = self.args
        if self.partial is not None:
            sinks.append(rr.FileSink(str(self.partial)))
        url = f'rerun+http://127.0.0.1:{args.grpc_port}/proxy'
        if args.web:
            for port in (args.grpc_port, args.web_port):
                _free(port)
            self.child = subprocess.Popen(   # it dies with this process, whatever kills it
                [_rerun_binary(), '--serve-web', '--bind', '127.0.0.1', '--port',
                 str(args.grpc_port), '--web-viewer-port', str(args.web_port)],
                stdin=subprocess.DEVNULL, preexec_fn=death_signal_hook())
            _wait_for_port(args.grpc_port, self.child)
            sinks.append(rr.GrpcSink(url))
            print(f'view: web viewer on http://127.0.0.1:{args.web_port}/?url='
                  f'rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{args.grpc_port}%2Fproxy', file=sys.stderr)
        elif not args.no_viewer:
            if sys.platform.startswith('linux') and not (
                    os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')):
                raise ViewError('no display for the native viewer: use --web (a browser on '
                                'this machine, or SSH port forwarding) or --save FILE.rrd')
            rr.spawn(port=args.grpc_port, connect=False, executable_path=_rerun_binary(),
                     hide_welcome_screen=True)
            sinks.append(rr.GrpcSink(url))
        if not sinks:
            raise ViewError('nothing to show on: --no-viewer needs --save')
        stream.set_sinks(*sinks, default_blueprint=blueprint())

    def close(self, stream, complete: bool, keep_serving: bool) -> None:
        """Flush; move a complete file into place (else drop it); keep a web viewer if asked."""
        lost = None
        try:
            stream.flush()
        except RuntimeError as exc:    # a viewer that never connected (closed, crashed)
            lost = exc
        stream.disconnect()
        if self.partial is not None and self.partial.exists():
            if complete:
                os.replace(self.partial, self.save)
                print(f'view: wrote {self.save}', file=sys.stderr)
            else:
                self.partial.unlink()
        if self.child is not None:
            if keep_serving:
                print('view: the web viewer keeps serving until Ctrl-C', file=sys.stderr)
                try:
                    self.child.wait()
                except KeyboardInterrupt:
                    pass
            self.child.terminate()
            self.child.wait(timeout=10)
        if lost is not None:
            raise ViewError(f'the viewer did not take the data ({lost})')


def _scene(args, stream) -> CraneScene:
    params, _, flat = load_params_file(args.params)
    return CraneScene(stream, params, flat.get('joint_names', None) or
                      ('x_travel', 'z_lift', 'y_fork'))


def run(args, extra_ros_args: Iterable[str] = ()) -> int:
    """Run the view for parsed ``args``; return the exit status."""
    import rerun as rr
    sinks = Sinks(args)
    stream = rr.RecordingStream(APPLICATION, recording_id=None)
    scene = _scene(args, stream)
    if args.source is not None and not Path(args.source).exists():
        raise ViewError(f'{args.source}: no such bag directory or MCAP file')
    sinks.attach(stream)
    complete = interrupted = False
    try:
        if args.source is not None:
            count = replay(scene, args.source, args.namespace)
            print(f'view: {count} messages of {len(scene.counts)} topics from '
                  f'{args.source}', file=sys.stderr)
        else:
            from .view_live import run_live
            interrupted = run_live(scene, args.namespace, args.duration, list(extra_ros_args))
        complete = True
    finally:
        sinks.close(stream, complete, keep_serving=complete and args.source is not None
                    and not interrupted)
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Show the crane; 0 on success, 2 on a bad argument, file or missing extra (one line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    parser = build_parser()
    args = parser.parse_args(argv[:len(argv) - len(ros_args)])
    try:
        import rerun  # noqa: F401 (the optional extra)
    except ImportError:
        parser.exit(2, f'view: error: the view needs rerun-sdk, not installed: {EXTRA}\n')
    signal.signal(signal.SIGTERM, _interrupt)   # as Ctrl-C: the file is kept, the viewer ends
    try:
        return run(args, ros_args)
    except (ViewError, ConfigError, OSError) as exc:
        parser.exit(2, f'view: error: {exc}\n')
    except KeyboardInterrupt:
        return 0


if __name__ == '__main__':
    sys.exit(main())
