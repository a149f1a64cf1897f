# Parameters of command_watchdog: between task_priority_controller and a ros2_control
# forward command controller, which holds the last command forever (docs/ros2-control.md).
# ros2 run robotics2_ros command_watchdog --ros-args --params-file config/command_watchdog.yaml \
#   -r commands_in:=joint_velocity_commands -r commands_out:=/velocity_controller/commands
/**/command_watchdog:  # this node in any namespace
  ros__parameters:
    # [s] zeros once no valid command came for this long.  The command then lives at the
    # joints for this plus one velocity_controller update (10 ms at 100 Hz) plus the relay's
    # own latency: keep the sum below the controller's command_lifetime (default 0.1 s), or
    # raise command_lifetime to match (docs/ros2-control.md).
    command_timeout: 0.08
    rate_hz: 20.0       # [Hz] zeros repeated this often while no valid command comes
    num_joints: 3       # the velocity_controller's joints; 0 = the first valid command's length
