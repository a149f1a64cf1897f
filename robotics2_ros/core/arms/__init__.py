"""Arm models: what maps joint positions to frame poses and task Jacobians.

``planar``: the n-link planar arm of the exercises, in closed form (the fast path).  ``serial``:
any serial chain, on a Pinocchio model built from its URDF (``robotics2_ros.ros.urdf_model``
reads the description).  The solvers, limits and the control law see only task Jacobians and
task velocities, whichever model made them.
"""
