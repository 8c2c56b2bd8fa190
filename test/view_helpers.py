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

"""Reading a view's .rrd file back: each entity's columns by simulated time (rerun.chunk)."""

from collections import defaultdict

import numpy as np
import rerun as rr
from rerun.chunk import RrdReader

from transelevator_ros.tools.view_scene import CraneScene, TIMELINE


def recording_to(path, **scene_options):
    """Return (stream, scene) writing a recording into the file ``path``."""
    stream = rr.RecordingStream('transelevator_ros_test')
    stream.save(str(path))
    return stream, CraneScene(stream, **scene_options)


def close(stream) -> None:
    stream.flush()
    stream.disconnect()


def read_rrd(path):
    """
    Return {entity: {column: [(sim_time ns or None if static, value), ...]}} of a file.

    Column names are Rerun's (``Scalars:scalars``, ``Transform3D:translation``, ...); the
    rows of one entity are sorted by time.
    """
    out = defaultdict(lambda: defaultdict(list))
    for chunk in RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        times = [None] * batch.num_rows
        if TIMELINE in names:
            times = batch.column(TIMELINE).cast('int64').to_pylist()
        for name in names:
            if ':' not in name or name.startswith('rerun.'):
                continue
            for t, value in zip(times, batch.column(name).to_pylist()):
                out[chunk.entity_path][name].append((t, value))
    for columns in out.values():
        for rows in columns.values():
            rows.sort(key=lambda row: -1 if row[0] is None else row[0])
    return out


def series(data, entity):
    """Return the stamps (ns) and values (n, k) of an entity's Scalars."""
    rows = data[entity]['Scalars:scalars']
    return (np.array([t for t, _ in rows], dtype=np.int64),
            np.array([v for _, v in rows], dtype=float))


def translations(data, entity):
    """Return the stamps (ns) and the (n, 3) translation vectors of an entity's Transform3D."""
    rows = [(t, v) for t, v in data[entity]['Transform3D:translation'] if t is not None]
    return (np.array([t for t, _ in rows], dtype=np.int64),
            np.array([v[0] for _, v in rows], dtype=float))
