# Parameters of task_priority_controller.
# ros2 run robotics2_ros task_priority_controller --ros-args \
#   --params-file config/task_priority_controller.yaml
/**/task_priority_controller:  # this node in any namespace (the demo runs it in /arm3r)
  ros__parameters:
    joint_names: [joint1, joint2, joint3]
    joint_convention: relative      # relative (DH, URDF joint positions) or absolute (exercise)
    link_lengths: [1.0, 1.0, 1.0]   # m
    # The task stack, highest priority first.  Types: position, position_x, position_y,
    # orientation; link 1..n.  A node's own section holds only what it declares (any other
    # name stops it): <task>.reference_topic is kinematics_node's.  One file for both nodes:
    # put the stack under /**: (docs/task-stacks.md).
    tasks: [ee, height]
    ee:
      type: position                # tip (x, y) of link 3: the end effector
      link: 3
      desired_topic: ee_velocity_desired              # TwistStamped, m/s
    height:
      type: position_y              # the height of the tip of link 2 (the exercise's y_a)
      link: 2
      desired_topic: second_link_height_rate_desired  # Float64, m/s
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
    # joint_limits:                   # a limit switched on needs its values: none defaults
    #   joint2:
    #     has_position_limits: true
    #     min_position: -1.2          # rad
    #     max_position: 1.2
    #     has_velocity_limits: true
    #     max_velocity: 1.0           # rad/s
    #     has_acceleration_limits: false
    #     max_acceleration: 0.0       # rad/s^2
