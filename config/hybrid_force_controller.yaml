# Parameters of hybrid_force_controller (hybrid force/motion law of a URDF arm whose link is
# held on a plane or a line, docs/hybrid-control.md). robot_description, base_link, tip_link and
# the constraint.* table are constrained_arm_simulator's: one file can serve both.
/**/hybrid_force_controller:
  ros__parameters:
    robot_description: ''       # the URDF text; empty: the robot_description topic
    base_link: ''               # empty: the root link
    tip_link: ''                # empty: the end of the only movable chain
    constraint.type: plane      # plane (1 row) | line (2 rows)
    constraint.link: ''         # empty: tip_link
    constraint.point: [0.0, 0.0, 0.0]       # [m], base_link axes
    constraint.normal: [0.0, 0.0, 1.0]      # plane; lambda > 0 pushes the link along it
    constraint.direction: [1.0, 0.0, 0.0]   # line
    gravity: [0.0, 0.0, -9.81]  # [m/s^2], base_link axes
    # Law (settable at run time).
    velocity_gain: 20.0         # kd [1/s] on the tangent velocity error
    orientation_gain: 100.0     # ko [1/s^2] on log(R_d R^T), the orientation held
    angular_velocity_gain: 20.0 # kw [1/s]
    posture_gain: 25.0          # kq [1/s^2], in the dynamically consistent null space
    posture_damping: 10.0       # kqd [1/s]
    hold_start_posture: true    # the posture is the first joint_states answered
    posture: [0.0]              # with hold_start_posture false: one entry per joint
    force_integral_gain: 20.0   # ki [1/s], 0 = feed-forward (model force error integrated)
    force_integral_limit: 20.0  # [N] bound on each row of the integral correction
    effort_limit_scale: 1.0     # efforts clamped to the URDF's <limit effort> times this
    command_timeout: 0.1        # [s] older inputs are stale
    stale_input: halt           # halt (v_d = 0, lambda_d = 0, integral held) | zero_task
    predict_state: true         # the law answers the state one control step ahead
    watchdog_rate_hz: 20.0      # [Hz] zero efforts while joint_states are missing
    diagnostics_rate_hz: 1.0    # [Hz]
    executor: events            # rclpy executor: events | single_threaded
