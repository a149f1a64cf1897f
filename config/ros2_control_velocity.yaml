# ros2_control for an arm driven by task_priority_controller (docs/ros2-control.md):
# joint_state_broadcaster publishes /joint_states, velocity_controller takes joint velocities
# [rad/s] as std_msgs/Float64MultiArray on /velocity_controller/commands.
# Not a file for this package's nodes: give it to controller_manager's ros2_control_node
# (--params-file) and to the spawner of velocity_controller (--param-file: on Jazzy a
# controller reads its parameters from the spawner, not from the controller manager's file).
controller_manager:
  ros__parameters:
    update_rate: 100  # Hz (an integer)
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    velocity_controller:
      type: velocity_controllers/JointGroupVelocityController

velocity_controller:
  ros__parameters:
    # task_priority_controller's joint_names, in the same order: entry i of a command goes
    # to joints[i].
    joints: [joint1, joint2, joint3]
