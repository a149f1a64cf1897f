"""Constrained dynamics of any arm whose link is held on a plane or a line (no ROS)."""
