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

"""The ``transelevator`` command: one entry point for the offline tools, by subcommand."""

import importlib
import sys
from typing import Optional, Sequence

SUBCOMMANDS = {
    'simulate': ('transelevator_ros.tools.simulate',
                 'run the model offline on an input schedule, write a CSV'),
    'analyze': ('transelevator_ros.tools.analyze',
                'linear analysis of the model beside section 6 of the paper'),
    'excite': ('transelevator_ros.tools.excite',
               'write an identification input schedule (PRBS, steps, chirp) as CSV'),
    'identify': ('transelevator_ros.tools.identify',
                 'fit the model to a recording (CSV or bag), write a params file'),
    'view': ('transelevator_ros.tools.view',
             'the crane live or from a bag in the Rerun viewer (the view extra)'),
    'monitor': ('transelevator_ros.tools.monitor', 'find faults in a recording (shadow monitor)'),
}
"""Subcommand name: (module with a ``main(argv)``, one-line summary)."""


def usage() -> str:
    """Return the usage text listing the subcommands."""
    width = max(len(name) for name in SUBCOMMANDS)
    lines = ['usage: transelevator SUBCOMMAND [options]   (transelevator SUBCOMMAND --help)',
             '', 'Offline tools of transelevator_ros (no ROS graph needed):']
    lines += [f'  {name:<{width}}  {summary}' for name, (_, summary) in SUBCOMMANDS.items()]
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Dispatch to a subcommand; exit 0 for --help, 2 for an unknown subcommand."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ('-h', '--help'):
        print(usage())
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f'transelevator: unknown subcommand {name!r}\n{usage()}', file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    return module.main(rest)


if __name__ == '__main__':
    sys.exit(main())
