"""Velocity-level inverse kinematics: task Jacobians and velocities in, joint velocities out.

``velocity_ik``: eq. (4), its alpha form, J_E^-1, the recursive and damped task priority.
``closed_form_ik``: eq. (4) in closed form for the exercise's shape.  ``sns``: saturation in
the null space, strict priorities inside a joint-velocity box.
"""
