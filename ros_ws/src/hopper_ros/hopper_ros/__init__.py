"""hopper_ros: what the hopper's ROS 2 nodes share (names, QoS, message layouts, parameter and main helpers)."""
