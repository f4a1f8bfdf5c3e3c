"""Getting programs onto the robot: the one SSH wrapper (`ssh`) that `armctl push` uses."""
