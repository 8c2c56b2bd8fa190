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

"""The validator's output directory: a rerun refuses, and no write ever replaces a file."""

import errno
import os

import pytest

from transelevator_ros.core import outdir
from transelevator_ros.core.outdir import OutputDirError, prepare, publish


def snapshot(directory):
    return {str(p.relative_to(directory)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(directory.rglob('*'))}


@pytest.mark.parametrize('earlier', [('report.json',), ('bag',), ('report.png', 'bag')],
                         ids=['report', 'bag', 'figure-and-bag'])
def test_a_directory_with_earlier_results_is_refused_and_left_as_it_was(tmp_path, earlier):
    for name in earlier:
        if name == 'bag':
            (tmp_path / 'bag').mkdir()
            (tmp_path / 'bag' / 'bag.mcap').write_bytes(b'earlier bag')
        else:
            (tmp_path / name).write_bytes(b'earlier ' + name.encode())
    before = snapshot(tmp_path)
    with pytest.raises(OutputDirError, match=r'already holds .* from an earlier run: not '
                       'overwriting, choose another output_dir'):
        prepare(tmp_path)
    assert snapshot(tmp_path) == before


def test_a_new_or_unrelated_directory_is_accepted_and_nothing_is_written(tmp_path):
    (tmp_path / 'notes.txt').write_text('mine')
    assert prepare(tmp_path) == tmp_path
    assert prepare(tmp_path / 'a' / 'b') == tmp_path / 'a' / 'b'
    assert snapshot(tmp_path) == {'notes.txt': b'mine', 'a': None, 'a/b': None}


def test_an_unwritable_directory_is_refused_at_start(tmp_path, monkeypatch):
    # root ignores permission bits: simulate what a read-only directory answers
    def refuse(*args, **kwargs):
        raise PermissionError(errno.EACCES, 'Permission denied')
    monkeypatch.setattr(outdir.tempfile, 'mkstemp', refuse)
    with pytest.raises(OutputDirError, match=r'cannot write \(Permission denied\)$'):
        prepare(tmp_path)
    assert snapshot(tmp_path) == {}


def test_a_file_where_the_directory_should_be_is_refused(tmp_path):
    (tmp_path / 'file').write_text('x')
    with pytest.raises(OutputDirError, match=r'exists and is not a directory'):
        prepare(tmp_path / 'file')
    with pytest.raises(OutputDirError, match=r'cannot create \(Not a directory\)'):
        prepare(tmp_path / 'file' / 'sub')


def test_publish_writes_a_new_file_whole(tmp_path):
    publish(tmp_path / 'report.json', lambda stream: stream.write('{"status": "ok"}\n'))
    publish(tmp_path / 'report.png', lambda stream: stream.write(b'\x89PNG'), binary=True)
    assert snapshot(tmp_path) == {'report.json': b'{"status": "ok"}\n',
                                  'report.png': b'\x89PNG'}
    assert oct(os.stat(tmp_path / 'report.json').st_mode & 0o777) == '0o644'


def test_publish_never_replaces_an_existing_file(tmp_path):
    (tmp_path / 'report.json').write_text('the good report')
    with pytest.raises(OutputDirError, match='appeared meanwhile .*: not replaced'):
        publish(tmp_path / 'report.json', lambda stream: stream.write('an error stub'))
    assert snapshot(tmp_path) == {'report.json': b'the good report'}


def test_a_full_disk_leaves_no_partial_file_and_touches_nothing(tmp_path):
    (tmp_path / 'notes.txt').write_text('mine')

    def full(stream):
        stream.write('{"half": ')
        raise OSError(errno.ENOSPC, 'No space left on device')
    with pytest.raises(OSError, match='No space left on device'):
        publish(tmp_path / 'report.json', full)
    assert snapshot(tmp_path) == {'notes.txt': b'mine'}
