# Parameters of arm_simulator (velocity-controlled 3R plant).
/**/arm_simulator:  # this node in any namespace (the demo runs it in /arm3r)
  ros__parameters:
    joint_names: [joint1, joint2, joint3]
    joint_convention: relative      # relative (DH, URDF joint positions) or absolute (exercise)
    link_lengths: [1.0, 1.0, 1.0]   # m
    rate_hz: 100.0
    command_timeout: 0.1            # s
    initial_positions: [0.2, 0.7, -1.5]  # rad, relative: absolute link angles (0.2, 0.9, -0.6)
