# Parameters of rp_hybrid_controller (hybrid force/motion law of the RP arm on x = k).
# The model has the names and defaults of rp_simulator's: one file can serve both, or set
# them apart on purpose to study a model mismatch (docs/hybrid-control.md).
/**/rp_hybrid_controller:  # this node in any namespace (the demo runs it in /rp)
  ros__parameters:
    link1_inertia: 0.5          # I1 [kg m^2], >= 0
    link2_inertia: 0.2          # I2 [kg m^2], >= 0
    link2_mass: 2.0             # m2 [kg], > 0
    link2_com_offset: 0.3       # d [m], centre of mass of link 2 behind the end-effector
    line_x: 1.0                 # k [m], > 0: the constraint line x = k
    link1_mass: 0.0             # m1 [kg], >= 0
    link1_com_distance: 0.0     # d_c1 [m] (the seed assumes 0)
    gravity: [0.0, 0.0]         # (gx, gy) [m/s^2]; (0, 0): horizontal plane
    # Law (settable at run time).
    velocity_gain: 20.0         # kd [1/s] on v_d - ydot
    position_gain: 100.0        # kp [1/s^2] on y_r - y, with a fresh line_position_reference
    # ki [1/s], 0 = feed-forward: integrates the model's force error delta_m = lambda measured
    # (constraint_state) - the model's lambda for the measured state and the effort applied
    # there, e_I <- e_I + ki dt (-delta_m - e_I); not lambda_d - lambda measured, which winds
    # up on late measurements and stalls (docs/hybrid-control.md, "Force feedback").
    force_integral_gain: 20.0
    force_integral_limit: 20.0  # [N] bound on the integral correction
    effort_limits: [20.0, 50.0] # max |tau1| [N m], |f2| [N]; clamped and reported
    command_timeout: 0.1        # [s] older inputs are stale (receipt time)
    stale_input: halt           # halt (v_d = 0, lambda_d = 0, no y_r, integral held) | zero_task
    predict_state: true         # the law answers the state one control step ahead
    watchdog_rate_hz: 20.0      # [Hz] zero efforts while joint_states are missing
    diagnostics_rate_hz: 1.0    # [Hz]
    executor: events            # rclpy executor: events | single_threaded
