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

"""The crane's services, parameters and diagnostics, as the client calls and reads them."""

import re
from typing import List, Mapping, Optional, Sequence, Union

from rclpy.parameter import Parameter, parameter_value_to_python
from std_srvs.srv import SetBool, Trigger

from .process import SimProcessError
from .recording import NS_PER_S, stamp_ns

RESET_TIME = re.compile(r'at simulated time ([0-9.]+) s')
"""How sim_node's reset and pause replies name the simulated time."""


class ServicesMixin:
    """Services, parameters and diagnostics of the client (:class:`SimClient`)."""

    def diagnostic_status(self, suffix: str):
        """
        Return ``(values, level)`` of this sim's latest status named ``<fqn>: <suffix>``.

        ``suffix`` is ``'simulation'`` or ``'axis x'`` / ``'axis z'`` / ``'axis y'``; values is
        a dict of its key/values, level an int (0 OK, 1 WARN); (None, None) if none arrived.
        """
        for message in reversed(self.diagnostics):
            status = self._status_of(message, suffix)
            if status is not None:
                return _values_and_level(status)
        return None, None

    def next_diagnostic_status(self, suffix: str, count: int = 1,
                               since: Optional[float] = None):
        """
        Wait for ``count`` new /diagnostics messages of this sim stamped at ``since`` or later.

        A message's stamp is the simulated time the sim had reached when it wrote it, and
        messages on /diagnostics may be taken after samples written later; so a status
        stamped at or after ``since`` (default: the latest sample's time) describes the crane
        as it was then or later.  Returns ``(values, level)`` of the last one, as
        :meth:`diagnostic_status`.  Diagnostics come at ``diagnostics_rate`` of wall time
        (10 Hz from the fixture), also while the crane is paused or waits in lockstep.
        """
        start = len(self.diagnostics)
        low = round((self.time or 0.0) * NS_PER_S) if since is None else round(
            since * NS_PER_S)

        def matching():
            return [m for m in self.diagnostics[start:]
                    if stamp_ns(m) >= low and self._status_of(m, suffix) is not None]
        self.spin_until(lambda: len(matching()) >= count,
                        message=f'{count} new /diagnostics status {suffix!r} stamped at or '
                                f'after {low / NS_PER_S:g} s')
        return _values_and_level(self._status_of(matching()[-1], suffix))

    def _status_of(self, message, suffix: str):
        name = f'{self.fully_qualified_name}: {suffix}'
        for status in message.status:
            if status.name == name:
                return status
        return None

    def _call(self, client, request, what: str):
        self.spin_until(client.service_is_ready, message=f'{what} service not available')
        future = client.call_async(request)
        self.spin_until(future.done, message=f'no answer from the {what} service')
        return future.result()

    def reset(self) -> Optional[float]:
        """
        Reset the crane; return the simulated time it happened at, once its sample arrived.

        The crane is back at rest at ``initial_position`` with 0 V; time does not rewind; the
        sim publishes a sample of the reset state at that time and its grid restarts there.
        """
        count = len(self.states)
        response = self._call(self._reset_client, Trigger.Request(), 'reset')
        if not response.success:
            raise SimProcessError(f'reset failed: {response.message}')
        match = RESET_TIME.search(response.message)
        if match is None:
            return None
        t = float(match.group(1))
        step = round(t * self.physics_rate)
        self.grid.restart(step)
        stamp = round(step * NS_PER_S / self.physics_rate)
        self.spin_until(lambda: any(s.stamp == stamp for s in self.states[count:])
                        and self._complete(), message=f'no sample of the reset state at {t} s')
        return t

    def pause(self, paused: bool = True) -> str:
        """Call ``pause`` (True: freeze simulated time; False: resume); return its message."""
        return self._call(self._pause_client, SetBool.Request(data=bool(paused)),
                          'pause').message

    def get_parameters(self, *names: str) -> dict:
        """Return the sim's current values of ``names`` as Python values."""
        self.spin_until(self._parameters.services_are_ready, message='no parameter services')
        future = self._parameters.get_parameters(list(names))
        self.spin_until(future.done, message='no answer from get_parameters')
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, future.result().values)}

    def set_parameters(self, values: Union[Mapping[str, object], Sequence[Parameter]]):
        """Set parameters one by one; return their SetParametersResult list (reasons inside)."""
        future = self._parameters.set_parameters(_parameters(values))
        self.spin_until(future.done, message='no answer from set_parameters')
        results = future.result().results
        self._after_set(values, results)
        return results

    def set_parameters_atomically(self, values: Union[Mapping[str, object],
                                                      Sequence[Parameter]]):
        """Set parameters all or nothing; return the one SetParametersResult."""
        future = self._parameters.set_parameters_atomically(_parameters(values))
        self.spin_until(future.done, message='no answer from set_parameters_atomically')
        result = future.result().result
        self._after_set(values, [result] * len(_parameters(values)))
        return result

    def _after_set(self, values, results) -> None:
        for parameter, result in zip(_parameters(values), results):
            if parameter.name == 'publish_rate' and result.successful:
                self.publish_rate = float(parameter.value)
                last = round(self.states[-1].stamp * self.physics_rate / NS_PER_S) \
                    if self.states else 0
                self.grid.restart(last, self.publish_rate, 1)


def _parameters(values) -> List[Parameter]:
    if isinstance(values, Mapping):
        return [Parameter(name, value=value) for name, value in values.items()]
    return list(values)


def _values_and_level(status):
    """Return a DiagnosticStatus as (key/value dict, level as an int)."""
    level = status.level
    level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return {kv.key: kv.value for kv in status.values}, level
