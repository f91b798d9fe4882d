r"""The stepping reflex (beyond the paper): the swing foot goes where the body is pushed.

Off unless the task's ``side_step`` gain k_p > 0, rad per m/s. With u the torso's sideways speed and ū its moving
average, as for the sideways reflex (:mod:`alliance.walk.reflexes.sideways`), and ψ the phase of each leg
(:mod:`alliance.walk.gait`: ψ ∈ (0, π) is its swing),

    p^fb_k = k_p·(u_k − ū_k)                             rad, added to the swing leg's hip roll times max(0, sin ψ)

so that when the robot moves to its left faster than it has lately, the foot in the air is put down further to
the left, under where the body is going: the stepping strategy by which walkers, people and robots, take a
push that the ankles cannot hold (the lateral foot placement of Raibert's hopping and of capture-point
control). The fast gaits step sideways, so a push along their way is met by a longer step, and one against it
by a shorter one. Only the swing leg moves, and most at mid-swing, so that the stance foot keeps its grip.
With k_p = 0 nothing changes. Its ū is the sideways reflex's: the same average of the same speeds, so the two
reflexes together see one ū, bit for bit, though each keeps its own.

Example:
    >>> from alliance.walk.reflexes import REGISTRY
    >>> REGISTRY["side_step"].name, REGISTRY["side_step"].acts_on
    ('stepping reflex', 'step')
"""

from __future__ import annotations

from alliance.walk.reflexes._registry import Reflex, register_reflex
from alliance.walk.reflexes.sideways import SidewaysChange
from alliance.walk.state import BipedState

__all__ = ["MAX_SIDE_STEP", "SIDE_STEP", "SteppingLaw"]

#: The largest gain of the stepping reflex, rad of the swing leg's hip roll per m/s of change in sideways speed.
MAX_SIDE_STEP = 1.0


class SteppingLaw(SidewaysChange):
    """The stepping reflex's law for one episode: p^fb = k_p·(u − ū) (before the gait's swing weighting).

    Args:
        gain: k_p, rad of the swing leg's hip roll per m/s of change in sideways speed.
        period: The control period Δ, s.
    """

    def __call__(self, state: BipedState, heading: float) -> float:
        """The swing hip roll to add this control step (times the gait's max(0, sin ψ)), rad."""
        speed, mean = self.speeds(state, heading)
        return self.gain * (speed - mean)


#: The stepping reflex's declaration (registered).
SIDE_STEP = register_reflex(
    Reflex(
        key="side_step",
        name="stepping reflex",
        unit="rad of the swing leg's hip roll per m/s of change in sideways speed",
        most=MAX_SIDE_STEP,
        symbol="k_p",
        acts_on="step",
        law=SteppingLaw,
    )
)
