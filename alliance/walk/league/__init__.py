"""The RoboCup league's own simulator as a backend of the walking task: ``rcssservermj`` and its robots.

The league's server (package ``rcsssmj``, installed in an environment of its own: :data:`INSTALL_LINE`) ships
robots nobody here wrote, Booster K1 and T1. This subpackage runs the paper's scenario on them:

- :mod:`.install`: where the server is, its Python, its model files and their digest;
- :mod:`.robots`: each robot as data (model, joint map onto the gait, gains, standing pose, fall rule);
- :mod:`.server`: servers the project starts and owns (``auto``), or the user's (``HOST:PORT``), and the wire format;
- :mod:`.agent`: the gait generator and fixed controller as the league agent, and the energy of its PD law;
- :mod:`.episode`: one episode through a server, or in-process on the same model files with this MuJoCo;
- :mod:`.task`: the scenario as a task and as the paper's optimization problem.

Example:
    >>> from alliance.walk.league import LeagueTask
    >>> task = LeagueTask("K1", league="inprocess", duration=2.0)
    >>> task.version
    'league_K1/league_walk_v1/gait_v1/inprocess/start=-27,-6;heading=0;target=-9,6;duration=2'
"""

from alliance.walk.league.install import ENV_BIN, INSTALL_LINE, LEAGUE_VERSION, find_executable, league_install
from alliance.walk.league.robots import ROBOTS, Robot, RobotSpec, robot_spec
from alliance.walk.league.task import LeagueEvaluator, LeagueTask

__all__ = [
    "ENV_BIN",
    "INSTALL_LINE",
    "LEAGUE_VERSION",
    "ROBOTS",
    "LeagueEvaluator",
    "LeagueTask",
    "Robot",
    "RobotSpec",
    "find_executable",
    "league_install",
    "robot_spec",
]
