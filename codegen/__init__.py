"""zmc-gait code generation: robot file -> trajectory -> gait -> kinematics -> pulses -> program."""

__version__ = "0.1.0"
