# Parameters of kinematics_node (node name: kinematics).
# ros2 run robotics2_ros kinematics_node --ros-args --params-file config/kinematics.yaml
/**/kinematics:  # this node in any namespace (the demo runs it in /arm3r)
  ros__parameters:
    joint_names: [joint1, joint2, joint3]
    joint_convention: relative      # relative (DH, URDF joint positions) or absolute (exercise: link angles from x0)
    link_lengths: [1.0, 1.0, 1.0]   # m
    # The task stack, highest priority first.  Types: position, position_x, position_y,
    # orientation; link 1..n.  A node's own section holds only what it declares (any other
    # name stops it): <task>.desired_topic is the controller's.  One file for both nodes:
    # put the stack under /**: (docs/task-stacks.md).
    tasks: [ee, height]
    ee:
      type: position                # tip (x, y) of link 3: the end effector
      link: 3
      reference_topic: ee_position_reference          # PointStamped, m
    height:
      type: position_y              # the height of the tip of link 2 (the exercise's y_a)
      link: 2
      reference_topic: second_link_height_reference   # Float64, m
    strict_joint_names: false       # true: refuse joint_states that name other joints too
    singular_threshold: 0.001       # m/rad: a margin (sigma_min_j1, norm_j2, sigma_min_je, sigma_j2p1) below this raises its flag
    warn_threshold: 0.05            # m/rad: a margin below this is a WARN on /diagnostics
    hysteresis_factor: 1.2          # a level comes down once margins exceed 1.2 x its threshold
    diagnostics_rate_hz: 1.0
    frame_id: base_link
    markers_rate_hz: 10.0           # markers (RViz, Foxglove) at most this often, 0 = off
