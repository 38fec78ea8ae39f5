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
    gui: false                # open the PyBullet GUI (needs a display); hopper launch --gui sets it
    # robot wear: changeable on the running sim (hopper param set /hopper_sim NAME VALUE), from the next
    # physics step on and kept for every later episode; a value outside its [range] is refused
    spring_stiffness: 3000.0  # N/m, leg spring [500, 10000]
    spring_damping: 10.0      # N s/m, leg spring damping [0, 200]
    hip_torque_limit: 20.0    # N m, most torque of a hip servo [0.5, 50]
    hip_velocity_limit: 8.0   # rad/s, fastest hip speed [0.5, 20]
    foot_friction: 1.0        # foot-ground friction coefficient [0.05, 2]
    imu_roll_bias: 0.0        # rad, added to the measured body roll [-0.35, 0.35]
    imu_pitch_bias: 0.0       # rad, added to the measured body pitch [-0.35, 0.35]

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
    policy: fixed             # fixed | random | learning | schedule | retune | table_bandit
    k_foot: 0.08              # fixed policy
    kp_att: 30.0
    kd_att: 0.1
    seed: 0                   # random policy; learning: the learner's generator
    # learning (online epsilon-greedy SARSA / Q-learning, one step per bound; hopper_core/online.py says why)
    algorithm: sarsa          # sarsa | q_learning
    epsilon: 0.2              # exploration rate of the first learning episode
    epsilon_decay: 0.99       # per episode
    epsilon_min: 0.02
    alpha: 10.0               # step size: each Q_i moves alpha * k_i of its gap (k_i ~ 1/N with partition)
    step_cap: 1.0             # largest alpha * max k_i (keeps the report's rule a contraction); 0 = no cap
    gamma: 0.9                # per decision (the report)
    per_step_discount: false  # true: gamma^steps per bound (then gamma near 0.998)
    rule: kernel_weighted     # kernel_weighted (the report's) | semi_gradient
    kernel_norm: partition    # report | none | partition (for the fit after warm-up)
    n_kernels: 200
    sigma2: 25.0
    warmup_bounds: 300        # random bounds around the hand-tuned gains before the fit (>= n_kernels)
    checkpoint_path: ""       # e.g. /var/lib/hopper/online_q.npz; resumed at start if it exists
    checkpoint_every_bounds: 500
    initial_q_file: ""        # start from this Q-function (.npz) when there is no checkpoint
    # schedule: a learned schedule (tree FQI, .npz of hopper learn --save-schedules; hopper launch --schedule)
    schedule_file: ""
    # retune (one gain vector per episode by GP-UCB over ageing episode returns; hopper_core/learning/retune.py)
    retune_prior_file: ""     # a prior sweep (JSON); empty: the hand-tuned gains alone at retune_prior_return
    retune_worn_prior_file: ""  # a prior sweep of a worn robot (JSON), observed at a flagged change; empty: none
    retune_baseline_file: ""  # a start baseline (JSON): returns learned with the start's share taken out; empty: raw
    retune_prior_return: 450.0
    retune_beta: 0.05         # width of the upper bound, posterior sds
    retune_memory: 50.0       # episodes after which an observation's noise variance has doubled
    retune_change_threshold: 5.0  # hop-signature shift (standard errors) that flags a change of the robot; 0 = never
    retune_forget: 2.0        # then what was observed before counts this many times noisier
    retune_prior_offset_sd: 0.0  # prior sd of the prior sweep's level (100s of return); make adapt: 0.6
    # table_bandit (one mode table per episode by Thompson sampling; hopper_core/learning/table_bandit.py)
    bandit_file: ""           # its tables and prior (.npz of tools/bandit_tables.py; e.g. schedules/ground-bandit.npz)
