"""The shared action space, in one place for the environment, the dataset and the policies.

An action is 7 numbers in [-1, 1]: 3 translation, 3 rotation (delta Euler angles), 1 gripper
close fraction. A full-scale action asks for these speeds; the environment steps at DEFAULT_HZ.
Pure constants, no imports: the learning and data code use them without the simulator.
"""

ACTION_DIM = 7
DEFAULT_HZ = 10.0
# Shared across robots (it is the shared environment): full-scale action = these speeds.
MAX_LIN_VEL_M_S = 0.25
MAX_ROT_VEL_RAD_S = 1.0
