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
Every Python file carries the Apache-2.0 header declared in package.xml.

ament_copyright is not on PyPI, so this checks the same thing directly.
"""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEADER = ('# Copyright 2026 The transelevator_ros authors',
          '# Licensed under the Apache License, Version 2.0')


def python_files():
    for folder in ('transelevator_ros', 'test', 'bench', 'examples'):
        yield from sorted((ROOT / folder).rglob('*.py'))
    yield ROOT / 'setup.py'


@pytest.mark.copyright
@pytest.mark.linter
def test_every_python_file_has_the_apache_header():
    missing = []
    for path in python_files():
        head = path.read_text(encoding='utf-8').splitlines()[:4]
        text = '\n'.join(head)
        if not all(line in text for line in HEADER):
            missing.append(str(path.relative_to(ROOT)))
    assert not missing, f'files without the Apache-2.0 header: {missing}'


def test_package_xml_declares_the_same_license():
    assert '<license>Apache-2.0</license>' in (ROOT / 'package.xml').read_text()
