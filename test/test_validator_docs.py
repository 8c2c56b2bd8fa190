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

"""docs/validator.md says what the code does: its parameter table is the declared one."""

from pathlib import Path

from transelevator_ros.core.validator_config import markdown_table, PARAMETERS, usage

DOC = Path(__file__).resolve().parent.parent / 'docs' / 'validator.md'
BEGIN = '<!-- BEGIN generated parameter table -->\n'
END = '\n<!-- END generated parameter table -->'


def test_the_parameter_table_of_the_docs_is_the_one_the_node_declares():
    text = DOC.read_text()
    assert text[text.index(BEGIN) + len(BEGIN):text.index(END)] == markdown_table()


def test_the_table_and_the_help_name_every_parameter_once():
    table = markdown_table()
    for name in PARAMETERS:
        assert table.count(f'| `{name}` |') == 1
        assert f'  {name} = ' in usage()
    assert len(table.splitlines()) == len(PARAMETERS) + 2


def test_the_docs_carry_no_machine_load_figures():
    text = DOC.read_text().lower()
    for word in ('load average', 'busy loop', '% cpu', 'of one core', 'under load'):
        assert word not in text, word
