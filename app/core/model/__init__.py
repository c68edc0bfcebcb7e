"""The robot: its URDF through Pinocchio, the compiled kinematics of its chain, and IK."""
