r"""The balance reflex (beyond the paper): the torso leans back the faster the robot moves forward.

Off unless the task's ``balance`` gain k > 0, rad of torso bend per m/s. Every control step, with v the torso's
horizontal speed along its heading (m/s, :meth:`BipedState.forward_speed
<alliance.walk.state.BipedState.forward_speed>`, read with the angles), the gait's torso bend gets

    b^fb = −k·v                                          rad, added to both hip pitches (:mod:`alliance.walk.gait`)

so the torso leans back the faster it moves forward: a push forwards is met by a lean backwards at once,
where the open-loop gait answers only through the walking commands, which follow the position. The steady
part of −k·v (a constant lean at the gait's own speed) is one the search can offset with ``bend_velocity``.
:func:`balance_bend` computes it; with k = 0 the episode is the paper's, bit for bit.

Example:
    >>> from alliance.walk.reflexes import REGISTRY
    >>> REGISTRY["balance"].name, REGISTRY["balance"].acts_on
    ('balance reflex', 'bend')
"""

from __future__ import annotations

from alliance.walk.reflexes._registry import Reflex, register_reflex
from alliance.walk.state import BipedState

__all__ = ["BALANCE", "MAX_BALANCE", "BalanceLaw", "balance_bend"]

#: The largest gain of the balance reflex, rad of torso bend per m/s (2: a lean of 1.4 rad at 0.7 m/s).
MAX_BALANCE = 2.0


def balance_bend(gain: float, forward_speed: float) -> float:
    """The balance reflex's term of the torso bend, rad: ``−gain·forward_speed``.

    Args:
        gain: The reflex gain k, rad of bend per m/s (the task's ``balance``), >= 0.
        forward_speed: The torso's horizontal speed along its heading, m/s.

    Returns:
        The bend to add, rad (negative: the torso leans back).

    Example:
        >>> balance_bend(0.2, 0.5)
        -0.1
    """
    return -gain * forward_speed


class BalanceLaw:
    """The balance reflex's law for one episode: b^fb = −k·v (it keeps no state).

    Args:
        gain: k, rad of torso bend per m/s of forward speed.
        period: The control period, s (unused: the law has no memory).
    """

    def __init__(self, gain: float, period: float) -> None:
        self.gain = float(gain)

    def __call__(self, state: BipedState, heading: float) -> float:
        """The torso bend to add this control step, rad."""
        return balance_bend(self.gain, state.forward_speed(heading))


#: The balance reflex's declaration (registered).
BALANCE = register_reflex(
    Reflex(
        key="balance",
        name="balance reflex",
        unit="rad of torso bend per m/s of forward speed",
        most=MAX_BALANCE,
        symbol="k",
        acts_on="bend",
        law=BalanceLaw,
    )
)
