"""hopper_experiments: the experiments on top of hopper_core (no ROS).

The report's reproduction (``hopper reproduce``), adaptation under wear (``hopper wear``), statistics, pictures,
the GIF renderer, the in-process demo and the Gymnasium environment ``HopperGain-v0``. Nothing in hopper_core
or in a node imports this package.
"""

__version__ = "0.1.0"
