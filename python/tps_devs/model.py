"""Parallel DEVS atomic models written in Python, coupled into the engine.

A model is a subclass of :class:`Atomic` with the PDEVS functions as methods. The engine
calls them as it calls its own models: ``output`` (λ) on an imminent model, then
``confluent`` if input arrived at the same instant, else ``internal``; ``external`` on a
model that only received input; ``time_advance`` after every transition.
"""

from __future__ import annotations

import math
from typing import List, Mapping, Optional, Sequence, Tuple, Union

from ._native import Message

#: What ``output`` returns: for each output port, a message or a list of them.
Outputs = Optional[Mapping[str, Union[Message, Sequence[Message]]]]
#: What ``external`` and ``confluent`` receive: (input port, message) in the engine's order.
Inputs = List[Tuple[str, Message]]


class Atomic:
    """A PDEVS atomic model ``<X, Y, S, δext, δint, δconf, λ, ta>``.

    Ports are named in ``input_ports`` and ``output_ports``. The state is whatever the
    subclass keeps on ``self``. A model that replaces the nerve terminal's ``action``
    has the output port ``ap`` and sends ``Message.action_potential(k)``, numbered from 0.

    A model that keeps a schedule of absolute times (as the built-in ``action`` does)
    may define ``next_event_time(self, last: float) -> float`` instead of relying on
    ``time_advance``: the engine then asks it for the absolute time of its next internal
    event after a transition at ``last``, so that the time does not pick up the rounding
    of ``last + (t - last)``.

    An exception raised in any method stops the run: ``Scene.run`` raises
    :class:`tps_devs.ModelError` naming the model, the method and the simulated time,
    with the model's exception (and its traceback) as its cause.
    """

    input_ports: Sequence[str] = ()
    output_ports: Sequence[str] = ()

    def time_advance(self) -> float:
        """ta(s): the time to the next internal event; ``math.inf`` when passive."""
        return math.inf

    def output(self) -> Outputs:
        """λ(s): the outputs at the next internal event, by output port."""
        return None

    def internal(self) -> None:
        """δint(s): the internal transition."""

    def external(self, elapsed: float, inputs: Inputs) -> None:
        """δext(s, e, x): input arrived ``elapsed`` after the last transition."""

    def confluent(self, inputs: Inputs) -> None:
        """δconf(s, x): an internal event and input at once; δint then δext by default."""
        self.internal()
        self.external(0.0, inputs)


__all__ = ["Atomic", "Inputs", "Outputs"]
