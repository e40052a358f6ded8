"""UR3e (6-DOF, ur_rtde). Placeholder: the `ur3e` LeRobot robot config lands with the real-robot issue."""
