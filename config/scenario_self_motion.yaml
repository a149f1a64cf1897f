# Self-motion: the end-effector holds still while the tip of link 2 is asked to keep rising.
# The arm moves in the null space of J1 until y_a reaches its extreme on the self-motion
# manifold: an algorithmic singularity of the "first two links aligned" kind, where eq. (4)
# demands ever larger joint speeds and the robust variant stops smoothly.
scenario:
  name: self_motion
  description: primary task held, secondary pushed into an algorithmic singularity
  rate_hz: 50.0
  arm3r:
    initial_positions: [0.6, 0.2, 1.2]        # rad, absolute link angles
    references: true
    segments:
      - duration: 10.0
        ee_velocity: [0.0, 0.0]               # m/s
        second_link_height_rate: 0.1          # m/s
