"""Fill numba's on-disk cache (NUMBA_CACHE_DIR, as setup_env.sh sets it)
with every compiled kernel of tspfl, so that no node compiles at start-up
or on its first request. Run by tools/setup.sh (step 'numba').

It runs what the nodes run, with the argument types they run it with: the
planner's warm-up and one small plan of the Acrobot (search, plan output,
segment check, feedback design, closed-loop check with the controller's
tracking law on the simulator's physics), the simulator's physics and
its imperfect plant, the controller's Kalman filter and hold basin.
The kernels do not depend on the robot's size: one robot is enough.
"""

import os
import sys
import time

import numpy as np


def main() -> int:
    if not os.environ.get('NUMBA_CACHE_DIR'):
        print('warm_numba: NUMBA_CACHE_DIR is not set (source setup_env.sh)',
              file=sys.stderr)
        return 2
    t0 = time.monotonic()
    from tspfl_core import kernels
    from tspfl_core.goals import GoalSpec
    from tspfl_planner.planning import plan_swing_up
    from tspfl_planner.search import SearchOptions
    from tspfl_core.model import Robot, make_spec
    from tspfl_core.simulator import Simulator
    t_import = time.monotonic() - t0
    robot = Robot(make_spec('PA', mass=2.0, length=0.2, inertia=0.05,
                            torque_limit=2.0))
    kernels.warm_up(kernels.chain_params(robot))
    Simulator(robot, 1e-3).advance(np.zeros(robot.n), 2)
    z = np.zeros(robot.n)
    # an imperfect plant, the controller's Kalman filter and its hold basin
    from tspfl_core.balance import HoldBasin, upright_hold_gain
    from tspfl_core.estimation import EstimatorSettings, StateEstimator
    from tspfl_core.plant import Plant
    Plant.make(robot, viscous=0.01).steps(z, z, z, 1e-3)
    StateEstimator(robot, EstimatorSettings(kind='ekf'), 2e-3,
                   1e-3).update(z, z)
    upright = np.array([np.pi, 0.0])
    HoldBasin(robot, upright, upright_hold_gain(robot, upright, 2e-3,
                                                1e-3)[0], 2e-3, 1e-3)
    opts = SearchOptions(task='theta_com', action_half_width=(1.5,),
                         depth_limit=200, max_time=300.0,
                         goal=GoalSpec(level=1))
    out = plan_swing_up(robot, z, z, opts, seed=1)
    if out.plan is None or out.closed_loop is None:
        print(f'warm_numba: the warm-up plan stopped early ({out.message}): '
              f'some kernels may compile on first use', file=sys.stderr)
    print(f'    kernels compiled or loaded in {time.monotonic() - t0:.0f} s '
          f'(imports {t_import:.0f} s) into {os.environ["NUMBA_CACHE_DIR"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
