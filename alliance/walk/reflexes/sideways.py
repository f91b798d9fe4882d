r"""The sideways reflex (beyond the paper): the ankles roll against a change in sideways speed.

Off unless the task's ``side_balance`` gain k_s > 0, rad of ankle roll per m/s. Every control step, with u the
torso's horizontal speed to the left of its heading (m/s, :meth:`BipedState.sideways_speed
<alliance.walk.state.BipedState.sideways_speed>`) and ū its moving average,

    ū_0 = u_0,   ū_k = ū_{k−1} + a·(u_k − ū_{k−1}),   a = Δ / τ = 0.02 s / :data:`SIDE_TIME_CONSTANT`
    r^fb_k = −k_s·(u_k − ū_k)                            rad, added to both ankle rolls

so that when the robot moves to its left faster than it has lately, both ankles roll to tilt the legs and torso
to the right over the feet: the feet press on their left edges, the centre of pressure moves left and the
ground pushes the body back, as the ankles of a standing person do. Only the change counts: the fast gaits
sidestep (they walk at about 90° to their heading, docs/research/robustness.md), so u itself is their walking speed, and
a reflex on it would roll the ankles for good. :class:`SidewaysAverage` holds ū; with k_s = 0 nothing changes.

Example:
    >>> from alliance.walk.reflexes import REGISTRY
    >>> REGISTRY["side_balance"].name, REGISTRY["side_balance"].acts_on
    ('sideways reflex', 'roll')
"""

from __future__ import annotations

from alliance.walk.reflexes._registry import Reflex, register_reflex
from alliance.walk.state import BipedState

__all__ = ["MAX_SIDE_BALANCE", "SIDE_BALANCE", "SIDE_TIME_CONSTANT", "SidewaysAverage", "SidewaysChange", "SidewaysLaw"]

#: The largest gain of the sideways reflex, rad of ankle roll per m/s of change in sideways speed.
MAX_SIDE_BALANCE = 1.0
#: Time constant τ of the moving average ū of the sideways speed, s (20 control steps).
SIDE_TIME_CONSTANT = 0.4


class SidewaysAverage:
    """ū, the moving average of the sideways speed u over one episode (module docstring).

    Args:
        period: The control period Δ, s (it is called once per control step).

    Attributes:
        mean: ū of the last call, m/s (``None`` before the first).

    Example:
        >>> average = SidewaysAverage(0.02)
        >>> average(0.7), round(average(0.9), 4)   # the first speed is the average
        (0.7, 0.71)
    """

    def __init__(self, period: float) -> None:
        self._rate = period / SIDE_TIME_CONSTANT
        self.mean: float | None = None

    def __call__(self, sideways_speed: float) -> float:
        """Take u of this control step, m/s; return ū, m/s."""
        mean = self.mean
        mean = sideways_speed if mean is None else mean + self._rate * (sideways_speed - mean)
        self.mean = mean
        return mean


class SidewaysChange:
    """The part the sideways-speed reflexes share: a gain, and u with its moving average ū, each control step.

    Args:
        gain: The reflex's gain, rad per m/s of change in sideways speed.
        period: The control period Δ, s.
    """

    def __init__(self, gain: float, period: float) -> None:
        self.gain = float(gain)
        self.average = SidewaysAverage(period)

    def speeds(self, state: BipedState, heading: float) -> tuple[float, float]:
        """u of this control step and ū after it, m/s (call once per step: it advances the average)."""
        speed = state.sideways_speed(heading)
        return speed, self.average(speed)


class SidewaysLaw(SidewaysChange):
    """The sideways reflex's law for one episode: r^fb = −k_s·(u − ū).

    Args:
        gain: k_s, rad of ankle roll per m/s of change in sideways speed.
        period: The control period Δ, s.
    """

    def __call__(self, state: BipedState, heading: float) -> float:
        """The roll to add to both ankles this control step, rad."""
        speed, mean = self.speeds(state, heading)
        return self.gain * (mean - speed)


#: The sideways reflex's declaration (registered).
SIDE_BALANCE = register_reflex(
    Reflex(
        key="side_balance",
        name="sideways reflex",
        unit="rad of ankle roll per m/s of change in sideways speed",
        most=MAX_SIDE_BALANCE,
        symbol="k_s",
        acts_on="roll",
        law=SidewaysLaw,
    )
)
