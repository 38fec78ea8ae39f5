"""hopper_sim_node: the PyBullet hopper simulation on ROS 2 topics, with simulated time, lockstep and realtime modes."""
