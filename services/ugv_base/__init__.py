"""The UGV base: swerve kinematics, drive-to-pose control, and the base service."""
