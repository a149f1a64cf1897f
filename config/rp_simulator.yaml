# Parameters of rp_simulator (RP arm with its end-effector on the line x = k, real time).
# Model (read-only): the seed's horizontal-plane arm; the other links' data are optional.
/**/rp_simulator:  # this node in any namespace (the demo runs it in /rp)
  ros__parameters:
    link1_inertia: 0.5          # I1 [kg m^2], >= 0
    link2_inertia: 0.2          # I2 [kg m^2], >= 0
    link2_mass: 2.0             # m2 [kg], > 0
    link2_com_offset: 0.3       # d [m], centre of mass of link 2 behind the end-effector
    line_x: 1.0                 # k [m], > 0: the constraint line x = k
    link1_mass: 0.0             # m1 [kg], >= 0
    link1_com_distance: 0.0     # d_c1 [m] (the seed assumes 0)
    gravity: [0.0, 0.0]         # (gx, gy) [m/s^2]; (0, 0): horizontal plane
    # Integration (read-only).
    dt: 0.001                   # [s], in (0, 0.1]
    integrator: rk4             # rk4 | semi_implicit_euler | euler
    stabilization: projection   # none | baumgarte | projection
    baumgarte_alpha: 10.0       # [1/s], baumgarte only
    baumgarte_beta: 10.0        # [1/s], baumgarte only
    publish_clock: false        # true: /clock with the simulated time, stamps in it
    start_paused: false         # true: held until ~/pause false (a controller takes over first)
    # Run time (settable; initial_* take effect at the next ~/reset).
    initial_q1: 0.0             # [rad], |q1| <= 1.57079 (pi/2 - 1e-6 rounded down)
    initial_q1_rate: 0.0        # [rad/s]; q2dot from A qdot = 0
    publish_rate_hz: 100.0      # [Hz] ticks and joint_states, wall time
    real_time_factor: 1.0       # simulated s per wall s, 0 = as fast as possible
    command_timeout: 0.1        # [s] an older effort command counts as zero
    frame_id: base_link         # frame of markers
    markers_rate_hz: 10.0       # [Hz] markers at most this often (wall), 0 = off
    executor: single_threaded   # single_threaded | events (rclpy executor, read-only)
