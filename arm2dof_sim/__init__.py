"""The simulated rig (layer ``plant``): the arm's plant with friction and disturbance, the
drives' electrical model, the sensors, the simulator that steps them and its compiled
kernel (numba, optional), the simulator's parameters and the emulated CANopen drives.

Only the simulator's own modules and :mod:`arm2dof_control.apps` import this package. It
imports none of its modules (importing it loads nothing; ``kernel`` needs numba,
``drive_emulator`` and ``emulated_drive`` python-canopen); :mod:`.offline` runs whole
scenarios without ROS, :mod:`.nodes` is the ROS node.
"""

__all__ = [
    "actuator",
    "drive_emulator",
    "emulated_drive",
    "kernel",
    "nodes",
    "offline",
    "plant",
    "sim_params",
    "simulator",
]
