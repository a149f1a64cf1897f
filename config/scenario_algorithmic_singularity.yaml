# The exercise's story: the end-effector follows a constant desired velocity while the height of
# the tip of link 2 is commanded to sink; about 1.5 s in, the third link turns vertical
# (cos q3 = 0): an algorithmic singularity, where both tasks are feasible alone but not together.
# The start is well clear of it (sigma(J2 P1) = 0.27).
# The RP arm, meanwhile, is under rp_hybrid_controller: its end-effector presses on the line
# x = k (lambda_d < 0: the line pushes back towards the base) and slides up along it, back
# down pressing harder, then holds still under a sine force profile (held past the end).  The
# references change along half cosines (0.5 s, sine segments of 1 Hz), never by a step: the
# effort answering a step carries a step of acceleration (kd x 0.4 m/s = 8 m/s^2), which a late
# next command lets the plant apply open loop (held 0.1 s, it carried ydot to -0.6 m/s against
# -0.2).  The position reference (references: true) is the integral of the line velocity from
# where the end-effector starts: the plot's y_r (the demo shows it, position_gain 0: see
# RP_HYBRID_CONTROLLER_OVERRIDES in robotics2_ros/tools/suite.py).
#   scenario algorithmic_singularity [--part arm3r|rp_hybrid] [--duration S]
scenario:
  name: algorithmic_singularity
  description: 3R arm through a third-link-vertical algorithmic singularity; RP arm sliding along its line while pressing on it
  rate_hz: 50.0
  arm3r:
    initial_positions: [-0.15, 1.176, -1.154]  # rad, absolute link angles
    references: true
    segments:
      - duration: 4.0
        ee_velocity: [-0.167, -0.179]         # m/s
        second_link_height_rate: -0.102       # m/s
  rp_hybrid:
    references: true                          # also line_position_reference: y_r = y0 + int v_d
    segments:
      - duration: 0.5
        line_velocity: 0.0                    # m/s, desired ydot of the end-effector
        contact_force: -5.0                   # N, desired lambda (pressing)
      - duration: 0.5                         # v_d: 0 -> 0.2 m/s, 0.1 - 0.1 cos(2 pi t)
        line_velocity: 0.1
        contact_force: -5.0
        sine: {amplitude: {line_velocity: [0.1], contact_force: [0.0]}, frequency_hz: 1.0,
               phase_deg: -90.0}
      - duration: 2.0
        line_velocity: 0.2
        contact_force: -5.0
      - duration: 0.5                         # v_d: 0.2 -> -0.2 m/s, lambda_d: -5 -> -10 N
        line_velocity: 0.0
        contact_force: -7.5
        sine: {amplitude: {line_velocity: [0.2], contact_force: [2.5]}, frequency_hz: 1.0,
               phase_deg: 90.0}
      - duration: 2.0
        line_velocity: -0.2
        contact_force: -10.0
      - duration: 0.5                         # v_d: -0.2 -> 0 m/s, lambda_d: -10 -> -7.5 N
        line_velocity: -0.1
        contact_force: -8.75
        sine: {amplitude: {line_velocity: [0.1], contact_force: [1.25]}, frequency_hz: 1.0,
               phase_deg: -90.0}
      - duration: 4.0
        line_velocity: 0.0
        contact_force: -7.5
        sine: {amplitude: {line_velocity: [0.0], contact_force: [2.5]}, frequency_hz: 0.5}
