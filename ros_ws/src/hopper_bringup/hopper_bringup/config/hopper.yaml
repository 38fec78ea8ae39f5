# The one configuration of the hopper graph: the defaults of all three nodes.
# `hopper launch` passes this file to every node (--ros-args --params-file); so does the ROS 2 launch file.
# Units: SI (m, s, rad, N); times ending in _s are wall-clock seconds.
hopper_sim:
  ros__parameters:
    use_sim_time: true
    mode: lockstep            # lockstep | realtime
    control_rate_hz: 200.0    # control ticks per simulated second; physics runs at 1 kHz
    command_timeout_s: 1.0    # lockstep: wait this long for a tick's command, then apply the safe command
    gains_timeout_s: 0.5      # lockstep: wait this long for the scheduler's gains at a decision
    wait_for_scheduler: true
    episodes: 0               # 0 = run until stopped
    max_steps: 500            # 10 ms reward steps per episode (5 s)
    conditions: test          # test | train | random | fixed
    first_condition: 0
    seed: 0
    peer_timeout_s: 0.0       # 0 = wait for a controller forever

raibert_controller:
  ros__parameters:
    use_sim_time: true
    k_foot: 0.08              # s
    kp_att: 30.0              # 1/s
    kd_att: 0.1               # 1
    desired_velocity_x: 0.0   # m/s
    desired_velocity_y: 0.0   # m/s
    target_apex_height: 0.75  # m
    kp_flight: 20.0           # 1/s
    wait_for_gains: true      # lockstep; hopper launch --mode realtime sets it false
    gains_timeout_s: 0.5

q_scheduler:
  ros__parameters:
    use_sim_time: true
    policy: fixed             # fixed | random
    k_foot: 0.08
    kp_att: 30.0
    kd_att: 0.1
    seed: 0
