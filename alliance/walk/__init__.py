"""The walking task: a NAO-scale biped in MuJoCo, the paper's 9-parameter gait, its fixed controller, energy.

One call turns 9 gait parameters into a 20 s simulated episode of the paper's scenario (start at corner
A = (−9, −6) facing C = (9, −6), target B = (9, 6) on an 18 m × 12 m field) and returns how close the robot
got to the target and how much energy its motors spent.

- :mod:`alliance.walk.robot`: the robot model ``nao_v1``, built from the facts in ``data/nao_facts.json``;
- :mod:`alliance.walk.physics`: MuJoCo's integrator, friction cone and solver of the model, and their presets;
- :mod:`alliance.walk.gait`: the gait generator ``gait_v1`` and its 9 parameters;
- :mod:`alliance.walk.presets`: the named gaits (parameters and reflex gains, with their provenance);
- :mod:`alliance.walk.reflexes`: the reflexes of the controller (beyond the paper), one module each, and their
  registry;
- :mod:`alliance.walk.controller`: the fixed higher-level controller, the position loop, the controller of an
  episode;
- :mod:`alliance.walk.state`: named views of the biped's state (ground pose, torso height, uprightness, joints);
- :mod:`alliance.walk.task`: the episode and the task as an :class:`alliance.Problem`;
- :mod:`alliance.walk.outcome`: what an episode gives;
- :mod:`alliance.walk.robust`: robust problems, each candidate scored over perturbed episodes;
- :mod:`alliance.walk.problems`: the named problems of ``alliance optimize`` (``default``, ``paper``): the
  problem, its reflexes, the search and the check of its gait;
- :mod:`alliance.walk.perturb`: seeded perturbations of an episode (start, joints, ground, masses, motors,
  pushes, physics step) and their presets;
- :mod:`alliance.walk.render`: the trajectory plot (the paper's figure 1), video, interactive viewer.

Example:
    >>> from alliance.walk import WalkTask, REFERENCE_GAIT
    >>> outcome = WalkTask(duration=2.0).run(REFERENCE_GAIT)
    >>> outcome.fell
    False
"""

from alliance.walk.gait import (
    BALANCED_GAIN,
    BALANCED_GAIT,
    GAIT_PARAMETERS,
    GAIT_VERSION,
    PARAMETER_BOUNDS,
    PARAMETER_NAMES,
    REFERENCE_GAIT,
    ROBUST_GAIT,
    SIDESTEP_BALANCE,
    SIDESTEP_GAIT,
    SIDESTEP_SIDE_BALANCE,
    STEPPING_BALANCE,
    STEPPING_SIDE_BALANCE,
    STEPPING_SIDE_STEP,
    Gait,
    GaitParameter,
    check_params,
)
from alliance.walk.perturb import PRESETS as PERTURBATIONS
from alliance.walk.perturb import Perturbation, PerturbationSample, Push
from alliance.walk.physics import CONVERGED, DEFAULT_PHYSICS, PHYSICS_PRESETS, Physics, physics_preset
from alliance.walk.presets import (
    GAITS,
    NamedGait,
    named_gait,
    register_gait,
    unregister_gait,
)
from alliance.walk.reflexes import (
    Reflex,
    ReflexGains,
    register_reflex,
    unregister_reflex,
)
from alliance.walk.robot import JOINT_NAMES, MODEL_VERSION, build_model
from alliance.walk.state import BipedState
from alliance.walk.task import (
    FALL_HEIGHT,
    FALL_TILT,
    PROBLEM_VERSION,
    TASK_VERSION,
    SimulationDiverged,
    WalkEvaluator,
    WalkOutcome,
    WalkTask,
)

__all__ = [
    "BALANCED_GAIN",
    "BALANCED_GAIT",
    "CONVERGED",
    "DEFAULT_PHYSICS",
    "FALL_HEIGHT",
    "FALL_TILT",
    "GAITS",
    "GAIT_PARAMETERS",
    "GAIT_VERSION",
    "JOINT_NAMES",
    "MODEL_VERSION",
    "PARAMETER_BOUNDS",
    "PARAMETER_NAMES",
    "PERTURBATIONS",
    "PHYSICS_PRESETS",
    "PROBLEM_VERSION",
    "REFERENCE_GAIT",
    "ROBUST_GAIT",
    "SIDESTEP_BALANCE",
    "SIDESTEP_GAIT",
    "SIDESTEP_SIDE_BALANCE",
    "STEPPING_BALANCE",
    "STEPPING_SIDE_BALANCE",
    "STEPPING_SIDE_STEP",
    "TASK_VERSION",
    "BipedState",
    "Gait",
    "GaitParameter",
    "NamedGait",
    "Perturbation",
    "PerturbationSample",
    "Physics",
    "Push",
    "Reflex",
    "ReflexGains",
    "SimulationDiverged",
    "WalkEvaluator",
    "WalkOutcome",
    "WalkTask",
    "build_model",
    "check_params",
    "named_gait",
    "physics_preset",
    "register_gait",
    "register_reflex",
    "unregister_gait",
    "unregister_reflex",
]
