"""What the robot and its controller are: the robot file, its TOML form, the controller model."""
