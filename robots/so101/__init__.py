"""SO-101 (Feetech, 5-DOF + gripper). Placeholder: the robot config and TCP kinematics land with the
real-robot issue; LeRobot's own `so101_follower` already drives the arm."""
