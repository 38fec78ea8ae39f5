# The hopper graph as three containers of one image, one per node: docker compose -f docker/compose.yaml up
# Each runs `ros2 run <package> <executable> --ros-args --params-file <the installed hopper.yaml>`, as
# `hopper launch` and hopper.launch.py do. The containers share the host's network, IPC and PID namespaces,
# the setup ROS 2's and Fast DDS's docs give for containers: the nodes (and ROS 2 tools on the host, on the same
# ROS_DOMAIN_ID) discover each other, Fast DDS's shared memory works across them, and DDS GUIDs (which use the
# PID) cannot collide. ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE come from the caller's environment.
# To run another config, mount it over the installed file, e.g. under x-hopper:
#   volumes: ["./learn.yaml:/ws/install/hopper_bringup/share/hopper_bringup/config/hopper.yaml:ro"]
x-hopper: &hopper
  image: hopper-gains:jazzy
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  ipc: host
  pid: host
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
    ROS_AUTOMATIC_DISCOVERY_RANGE: ${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}

services:
  hopper_sim:
    <<: *hopper
    command: [ros2, run, hopper_sim, hopper_sim_node, --ros-args, --params-file,
              /ws/install/hopper_bringup/share/hopper_bringup/config/hopper.yaml]
  raibert_controller:
    <<: *hopper
    command: [ros2, run, raibert_controller, raibert_controller_node, --ros-args, --params-file,
              /ws/install/hopper_bringup/share/hopper_bringup/config/hopper.yaml]
  q_scheduler:
    <<: *hopper
    command: [ros2, run, q_scheduler, q_scheduler_node, --ros-args, --params-file,
              /ws/install/hopper_bringup/share/hopper_bringup/config/hopper.yaml]
