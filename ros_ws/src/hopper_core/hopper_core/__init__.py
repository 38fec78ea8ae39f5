"""hopper_core: the Raibert hopper, its controller, episodes and learners, as plain Python (no ROS).

Subpackages, each depending only on those listed before it:

* :mod:`hopper_core.robot`: the physical robot (parameters, URDF, the PyBullet simulation, gait phases,
  starts, pushes, the observation and command types). Only :mod:`hopper_core.robot.sim` imports PyBullet.
* :mod:`hopper_core.control`: Raibert's controller, the gains and their schedule, the gain policies.
* :mod:`hopper_core.task`: reward, episodes (the tick driver every runner shares) and evaluation.
* :mod:`hopper_core.learning`: the RBF Q-function, batch and online Q-learning, the best-fixed-gains tuner.

Experiments, statistics, pictures and the Gymnasium environment live in the ``hopper_experiments`` package,
which depends on this one and never the other way.
"""

__version__ = "0.1.0"
