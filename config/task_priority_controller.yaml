# Parameters of task_priority_controller.
# ros2 run robotics2_ros task_priority_controller --ros-args \
#   --params-file config/task_priority_controller.yaml
task_priority_controller:
  ros__parameters:
    joint_names: [joint1, joint2, joint3]
    joint_convention: relative      # relative (DH, URDF joint positions) or absolute (exercise)
    link_lengths: [1.0, 1.0, 1.0]   # m
    # The task stack, highest priority first (one block serves kinematics_node and the
    # controller; each reads the topics it uses).  Types: position, position_x, position_y,
    # orientation; link 1..n.
    tasks: [ee, height]
    ee:
      type: position                # tip (x, y) of link 3: the end effector
      link: 3
      desired_topic: ee_velocity_desired              # TwistStamped, m/s
      reference_topic: ee_position_reference          # PointStamped, m
    height:
      type: position_y              # the height of the tip of link 2 (the exercise's y_a)
      link: 2
      desired_topic: second_link_height_rate_desired  # Float64, m/s
      reference_topic: second_link_height_reference   # Float64, m
    strict_joint_names: false       # true: refuse joint_states that name other joints too
    method: task_priority           # task_priority | task_priority_alpha | robust | extended | sns
    feedback_gains: [0.0, 0.0, 0.0] # 1/s, on task_errors (ee.x, ee.y, height.y)
    joint_velocity_limit: 2.0       # rad/s
    saturation: uniform             # uniform | priority | clamp (not for sns: SNS is the saturation)
    command_lifetime: 0.1           # s, longest time the plant applies one command (its timeout): position limits -> velocity bounds over it
    recover_into_limits: false      # true: drive a joint past a position limit back, even without a desired input
    stale_input: halt               # halt (a stale input holds the whole command) | zero_task (its task only)
    executor: events                # events | single_threaded
    command_timeout: 0.1            # s
    robust_threshold: 0.1           # m/rad
    watchdog_rate_hz: 20.0
    diagnostics_rate_hz: 1.0
    # Joint limits, ros2_control's names, in joint_states coordinates (all off by default):
    # joint_limits:
    #   joint2:
    #     has_position_limits: true
    #     min_position: -1.2          # rad
    #     max_position: 1.2
    #     has_velocity_limits: true
    #     max_velocity: 1.0           # rad/s
    #     has_acceleration_limits: false
    #     max_acceleration: 0.0       # rad/s^2
