"""hopper_core: the Raibert hopper, its simulation, controller, reward, episodes and evaluation.

Pure Python: nothing here imports ROS, and only :mod:`hopper_core.sim` imports PyBullet.
"""

__version__ = "0.1.0"
