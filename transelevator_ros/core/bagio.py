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
rosbag2 bags (MCAP storage) written as messages come, and rebuilt after a SIGKILL (no rclpy).

Written with the ``mcap`` package's public :class:`mcap.writer.Writer` (profile ``ros2``,
schemas ``ros2msg`` from ``rosbags``' type store, CDR messages, uncompressed chunks of at most
:data:`CHUNK_SIZE` bytes) into ``<bag>/<bag name>.mcap``, plus rosbag2's ``metadata.yaml``
(version 9) at close, so ``rosbags``' Reader and ``ros2 bag`` read it.  Each finished chunk
goes straight to the operating system (the file is unbuffered), so a SIGKILL loses at most the
chunk being filled: :func:`recover_bag` rebuilds a readable bag from the complete chunks with
``mcap``'s :class:`mcap.stream_reader.StreamReader`, which ends a cut file by raising.
"""

import io
import os
from pathlib import Path
import struct
from typing import Dict, List, Optional

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, MCAP0_MAGIC, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

CHUNK_SIZE = 32 * 1024
"""Bytes per MCAP chunk: the most a SIGKILL loses (about 1 s of the simulator at 100 Hz)."""
MAX_FILE_SIZE = 64 * 1024 * 1024
"""Bytes per bag file: bounds the MCAP writer's index (about 1 MB of memory per file)."""
PROFILE = 'ros2'
ROSBAG2_VERSION = 9


class BagError(OSError):
    """A bag that cannot be created, written or recovered (one line)."""


class _WriteThrough:
    """The file as a stream for the MCAP writer: each write goes to the OS at once."""

    def __init__(self, path: Path):
        self._file = io.FileIO(path, 'xb')
        self._position = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            written = self._file.write(view)
            view = view[written:]
            self._position += written
        return len(data)

    def tell(self) -> int:
        return self._position

    def close(self) -> None:
        self._file.close()


def _typestore():
    return get_typestore(Stores.ROS2_JAZZY)


class _Span:
    """Message count and time span of a part of the bag (a file, or all of it)."""

    def __init__(self):
        self.count = 0
        self.first: Optional[int] = None
        self.last: Optional[int] = None

    def add(self, log_time: int) -> None:
        self.count += 1
        self.first = log_time if self.first is None else min(self.first, log_time)
        self.last = log_time if self.last is None else max(self.last, log_time)

    def times(self) -> Dict:
        start = self.first if self.first is not None else 0
        duration = self.last - self.first if self.first is not None else 0
        return {'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration}}


class BagWriter:
    """
    A new rosbag2 bag at ``path`` (a directory that must not exist), MCAP storage.

    The bag is split into files of about ``max_file_size`` bytes (``<name>.mcap``, then
    ``<name>_1.mcap``, ...; rosbag2's splitting), so the MCAP writer's index, which grows
    with each chunk, stays bounded however long the recording.

    :param chunk_size: bytes per MCAP chunk (default :data:`CHUNK_SIZE`)
    :param max_file_size: bytes per file before the next one starts (default
        :data:`MAX_FILE_SIZE`)
    :raises BagError: the directory exists or cannot be created
    """

    def __init__(self, path, chunk_size: Optional[int] = None,
                 max_file_size: Optional[int] = None):
        self.path = Path(path)
        try:
            self.path.mkdir()
        except OSError as exc:
            raise BagError(f'bag {self.path}: cannot create ({exc.strerror})') from None
        self.chunk_size = chunk_size or CHUNK_SIZE
        self.max_file_size = max_file_size or MAX_FILE_SIZE
        self._typestore = _typestore()
        self._definitions: Dict[str, bytes] = {}
        self.topics: Dict[int, Dict[str, str]] = {}
        self.counts: Dict[int, int] = {}
        self.span = _Span()
        self.files: List[Dict] = []
        self.closed = False
        self._open(f'{self.path.name}.mcap')

    def _open(self, name: str) -> None:
        self.file = self.path / name
        self._file_span = _Span()
        self._stream = _WriteThrough(self.file)
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=CompressionType.NONE)
        self._writer.start(profile=PROFILE, library='transelevator_ros')
        self._schemas: Dict[str, int] = {}
        for topic in self.topics.values():
            self._register(topic['name'], topic['type'])

    def _register(self, topic: str, msgtype: str) -> int:
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(
                msgtype, 'ros2msg', self._definitions[msgtype])
        return self._writer.register_channel(
            topic, 'cdr', self._schemas[msgtype], {'offered_qos_profiles': '[]'})

    def add_topic(self, topic: str, msgtype: str) -> int:
        """Register a topic of ROS type ``msgtype`` (e.g. ``std_msgs/msg/Float64``)."""
        if msgtype not in self._definitions:
            text, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            self._definitions[msgtype] = text.encode('utf-8')
        channel = self._register(topic, msgtype)
        self.topics[channel] = {'name': topic, 'type': msgtype,
                                'hash': self._typestore.hash_rihs01(msgtype)}
        self.counts[channel] = 0
        return channel

    def write(self, channel: int, log_time: int, data: bytes) -> None:
        """Add one serialised (CDR) message, stamped ``log_time`` ns."""
        self._writer.add_message(channel, log_time, bytes(data), log_time)
        self.counts[channel] += 1
        self.span.add(log_time)
        self._file_span.add(log_time)
        if self._stream.tell() >= self.max_file_size:
            self._finish_file()
            self._open(f'{self.path.name}_{len(self.files)}.mcap')

    def _finish_file(self) -> None:
        try:
            self._writer.finish()
        finally:
            self._stream.close()
        self.files.append({'path': self.file.name, **self._file_span.times(),
                           'message_count': self._file_span.count})

    def metadata(self) -> Dict:
        """Return rosbag2's ``rosbag2_bagfile_information``, as rosbags writes it."""
        files = self.files + ([] if self.closed else [
            {'path': self.file.name, **self._file_span.times(),
             'message_count': self._file_span.count}])
        return {
            'version': ROSBAG2_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [f['path'] for f in files],
            **self.span.times(),
            'message_count': self.span.count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t['name'], 'type': t['type'],
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': [],
                                    'type_description_hash': t['hash']},
                 'message_count': self.counts[channel]}
                for channel, t in self.topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'files': files,
            'custom_data': None,
            'ros_distro': 'jazzy',
        }

    def close(self) -> None:
        """Write the last file's MCAP summary and footer, then ``metadata.yaml``."""
        if self.closed:
            return
        text = yaml.safe_dump(self.metadata(), sort_keys=False)
        try:
            self._writer.add_metadata('rosbag2', {'serialized_metadata': text.strip()})
        finally:
            self._finish_file()
            self.closed = True
        temporary = self.path / '.metadata.yaml.tmp'
        text = yaml.safe_dump({'rosbag2_bagfile_information': self.metadata()},
                              sort_keys=False)
        temporary.write_text(text, encoding='utf-8')
        os.replace(temporary, self.path / 'metadata.yaml')

    def abort(self) -> None:
        """Close the file as it is: no summary, no metadata (:func:`recover_bag` reads it)."""
        if not self.closed:
            self.closed = True
            self._stream.close()


def _mcap_files(damaged) -> List[Path]:
    path = Path(damaged)
    if not path.is_dir():
        return [path]

    def order(file: Path):
        number = file.stem[len(path.name) + 1:] if file.stem.startswith(path.name + '_') \
            else ''
        return (int(number) if number.isdigit() else -1, file.name)
    files = sorted(path.glob('*.mcap'), key=order)
    if not files:
        raise BagError(f'{path}: no .mcap file to recover')
    return files


class _Recovery:
    """The rebuilt bag, created at its first topic, topics keyed by (name, type)."""

    def __init__(self, target):
        self.target = target
        self.out: Optional[BagWriter] = None
        self.channels: Dict[tuple, int] = {}
        self.counts: Dict[str, int] = {}
        self.seen_channels = False

    def channel(self, topic: str, msgtype: str) -> int:
        if self.out is None:
            self.out = BagWriter(self.target)
        if (topic, msgtype) not in self.channels:
            self.channels[(topic, msgtype)] = self.out.add_topic(topic, msgtype)
            self.counts.setdefault(topic, 0)
        return self.channels[(topic, msgtype)]

    def copy(self, path: Path) -> bool:
        """Copy the messages of one file's complete chunks; return False where it is cut."""
        schemas: Dict[int, Schema] = {}
        channels: Dict[int, Channel] = {}
        with open(path, 'rb') as source:
            if source.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
                raise BagError(f'{path}: not an MCAP file')
            source.seek(0)
            try:
                for record in StreamReader(source, validate_crcs=True).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                        self.seen_channels = True
                    elif isinstance(record, Message) and record.channel_id in channels:
                        channel = channels[record.channel_id]
                        self.write(channel.topic, schemas[channel.schema_id].name, record)
            except (McapError, struct.error, ValueError):
                return False  # a record cut short or damaged: the recoverable part ends here
            finally:
                for channel in channels.values():  # topics without messages too
                    self.channel(channel.topic, schemas[channel.schema_id].name)
        return True

    def write(self, topic: str, msgtype: str, record: Message) -> None:
        channel = self.channel(topic, msgtype)
        self.out.write(channel, record.log_time, record.data)
        self.counts[topic] += 1


def recover_bag(damaged, target) -> Dict[str, int]:
    """
    Rebuild a readable bag at ``target`` from the complete chunks of a killed recording.

    ``damaged`` is a bag directory without ``metadata.yaml`` (or one ``.mcap`` file) left by
    a SIGKILL: its last MCAP file has no summary or footer, and its last chunk may be cut
    short.  Every message of every complete chunk of every file is copied (read with
    ``mcap``'s StreamReader, which raises where a file is cut: the end of what is
    recoverable).  Return the number of messages recovered per topic.

    :raises BagError: not an MCAP file, or no complete chunk in it
    """
    files = _mcap_files(damaged)
    recovery = _Recovery(target)
    try:
        for path in files:
            try:
                complete = recovery.copy(path)
            except OSError as exc:
                if isinstance(exc, BagError):
                    raise
                raise BagError(f'{path}: cannot read ({exc.strerror})') from None
            if not complete:
                break
        if not recovery.seen_channels:
            raise BagError(f'{files[0]}: no complete chunk with channel definitions')
    except BaseException:
        if recovery.out is not None:
            recovery.out.abort()
        raise
    recovery.out.close()
    return recovery.counts
