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
from typing import Dict, Optional

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, MCAP0_MAGIC, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

CHUNK_SIZE = 32 * 1024
"""Bytes per MCAP chunk: the most a SIGKILL loses (about 1 s of the simulator at 100 Hz)."""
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


class BagWriter:
    """
    A new rosbag2 bag at ``path`` (a directory that must not exist), MCAP storage.

    :param chunk_size: bytes per MCAP chunk (default :data:`CHUNK_SIZE`)

    :raises BagError: the directory exists or cannot be created
    """

    def __init__(self, path, chunk_size: Optional[int] = None):
        self.path = Path(path)
        try:
            self.path.mkdir()
        except OSError as exc:
            raise BagError(f'bag {self.path}: cannot create ({exc.strerror})') from None
        self.file = self.path / f'{self.path.name}.mcap'
        self._stream = _WriteThrough(self.file)
        self._writer = Writer(self._stream, chunk_size=chunk_size or CHUNK_SIZE,
                              compression=CompressionType.NONE)
        self._writer.start(profile=PROFILE, library='transelevator_ros')
        self._typestore = _typestore()
        self._schemas: Dict[str, int] = {}
        self.topics: Dict[int, Dict[str, str]] = {}
        self.counts: Dict[int, int] = {}
        self.first = None
        self.last = None
        self.closed = False

    def add_topic(self, topic: str, msgtype: str) -> int:
        """Register a topic of ROS type ``msgtype`` (e.g. ``std_msgs/msg/Float64``)."""
        if msgtype not in self._schemas:
            text, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._writer.register_schema(
                msgtype, 'ros2msg', text.encode('utf-8'))
        channel = self._writer.register_channel(
            topic, 'cdr', self._schemas[msgtype], {'offered_qos_profiles': '[]'})
        self.topics[channel] = {'name': topic, 'type': msgtype,
                                'hash': self._typestore.hash_rihs01(msgtype)}
        self.counts[channel] = 0
        return channel

    def write(self, channel: int, log_time: int, data: bytes) -> None:
        """Add one serialised (CDR) message, stamped ``log_time`` ns."""
        self._writer.add_message(channel, log_time, bytes(data), log_time)
        self.counts[channel] += 1
        self.first = log_time if self.first is None else min(self.first, log_time)
        self.last = log_time if self.last is None else max(self.last, log_time)

    def metadata(self) -> Dict:
        """Return rosbag2's ``rosbag2_bagfile_information``, as rosbags writes it."""
        start = self.first if self.first is not None else 0
        duration = (self.last - self.first) if self.first is not None else 0
        count = sum(self.counts.values())
        return {
            'version': ROSBAG2_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [self.file.name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t['name'], 'type': t['type'],
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': [],
                                    'type_description_hash': t['hash']},
                 'message_count': self.counts[channel]}
                for channel, t in self.topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': self.file.name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': None,
            'ros_distro': 'jazzy',
        }

    def close(self) -> None:
        """Write the MCAP summary and footer, then ``metadata.yaml``."""
        if self.closed:
            return
        self.closed = True
        info = self.metadata()
        text = yaml.safe_dump(info, sort_keys=False)
        try:
            self._writer.add_metadata('rosbag2', {'serialized_metadata': text.strip()})
            self._writer.finish()
        finally:
            self._stream.close()
        temporary = self.path / '.metadata.yaml.tmp'
        text = yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False)
        temporary.write_text(text, encoding='utf-8')
        os.replace(temporary, self.path / 'metadata.yaml')

    def abort(self) -> None:
        """Close the file as it is: no summary, no metadata (:func:`recover_bag` reads it)."""
        if not self.closed:
            self.closed = True
            self._stream.close()


def _mcap_file(damaged) -> Path:
    path = Path(damaged)
    if path.is_dir():
        files = sorted(path.glob('*.mcap'))
        if not files:
            raise BagError(f'{path}: no .mcap file to recover')
        path = files[0]
    return path


def recover_bag(damaged, target) -> Dict[str, int]:
    """
    Rebuild a readable bag at ``target`` from the complete chunks of a killed recording.

    ``damaged`` is a bag directory without ``metadata.yaml`` (or its ``.mcap``) left by a
    SIGKILL: the MCAP file has no summary or footer, and its last chunk may be cut short.
    Every message of every complete chunk is copied (read with ``mcap``'s StreamReader, which
    raises where the file is cut: the end of what is recoverable).  Return the number of
    messages recovered per topic.

    :raises BagError: not an MCAP file, or no complete chunk in it
    """
    path = _mcap_file(damaged)
    try:
        source = open(path, 'rb')
    except OSError as exc:
        raise BagError(f'{path}: cannot read ({exc.strerror})') from None
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    out: Optional[BagWriter] = None
    mapping: Dict[int, int] = {}
    counts: Dict[str, int] = {}
    try:
        with source:
            if source.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
                raise BagError(f'{path}: not an MCAP file')
            source.seek(0)
            try:
                for record in StreamReader(source, validate_crcs=True).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message) and record.channel_id in channels:
                        if out is None:
                            out = BagWriter(target)
                        if record.channel_id not in mapping:
                            channel = channels[record.channel_id]
                            mapping[record.channel_id] = out.add_topic(
                                channel.topic, schemas[channel.schema_id].name)
                            counts[channel.topic] = 0
                        out.write(mapping[record.channel_id], record.log_time, record.data)
                        counts[channels[record.channel_id].topic] += 1
            except (McapError, struct.error, ValueError):
                pass  # a record cut short or damaged: the recoverable part ends here
        if out is None:
            if not channels:
                raise BagError(f'{path}: no complete chunk with channel definitions')
            out = BagWriter(target)
        for channel_id, channel in sorted(channels.items()):
            if channel_id not in mapping:
                mapping[channel_id] = out.add_topic(channel.topic,
                                                    schemas[channel.schema_id].name)
                counts[channel.topic] = 0
    except BaseException:
        if out is not None:
            out.abort()
        raise
    out.close()
    return counts
