"""The physical robot: parameters (SI), URDF, PyBullet simulation, gait phases, starts, pushes, data types."""
