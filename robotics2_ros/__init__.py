"""robotics2_ros: task-priority kinematics of a planar 3R arm and constrained RP dynamics."""
