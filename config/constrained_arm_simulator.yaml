# Parameters of constrained_arm_simulator (a URDF arm whose link is held on a plane or a line).
# The URDF does not fit here: give robot_description in a params file of its own (a
# `robot_description: |` block) or publish it on the robot_description topic (transient local,
# robot_state_publisher's), which is read while the parameter is empty.
/**/constrained_arm_simulator:  # this node in any namespace
  ros__parameters:
    # The arm (read-only).
    robot_description: ''       # URDF text; empty: the robot_description topic
    base_link: ''               # empty: the URDF's root link
    tip_link: ''                # empty: the end of the only movable chain
    # The constraint on constraint.link's origin, base_link axes (read-only).
    constraint.type: plane      # plane (1 row) | line (2 rows)
    constraint.link: ''         # empty: tip_link
    constraint.point: [0.0, 0.0, 0.0]      # [m] a point of the plane or line
    constraint.normal: [0.0, 0.0, 1.0]     # plane: a horizontal table; lambda > 0 pushes up
    constraint.direction: [1.0, 0.0, 0.0]  # line only
    gravity: [0.0, 0.0, -9.81]  # [m/s^2] base_link axes
    # initial_positions, initial_velocities: chain order, one per joint; not given, the
    # mid-point of each joint range and zeros. Projected onto the constraint at start-up and
    # at each ~/reset.
    # Integration (read-only).
    dt: 0.001                   # [s], in (0, 0.1]
    stabilization: projection   # projection | baumgarte | none
    baumgarte_alpha: 10.0       # [1/s], baumgarte only
    baumgarte_beta: 10.0        # [1/s], baumgarte only
    publish_clock: false        # true: /clock with the simulated time, stamps in it
    start_paused: false         # true: held until ~/pause false (a controller takes over first)
    # Run time (settable).
    publish_rate_hz: 100.0      # [Hz] ticks and joint_states, wall time
    real_time_factor: 1.0       # simulated s per wall s, 0 = as fast as possible
    command_timeout: 0.1        # [s] an older effort command counts as zero
    frame_id: ''                # frame of markers; empty: base_link
    markers_rate_hz: 10.0       # [Hz] markers at most this often (wall), 0 = off
    executor: single_threaded   # single_threaded | events (rclpy executor, read-only)
