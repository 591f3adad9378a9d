"""Franka Panda constants shared by the MJX tasks and the MuJoCo C physics (Playground's
`panda.py`): a leaf module, so `backend_c` reads them without importing the env (`base`)."""

from __future__ import annotations

import numpy as np

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
# robosuite's Panda initial posture: EE at about (-0.10, 0, 1.00), gripper pointing down.
HOME_QPOS = np.array([0.0, np.pi / 16, 0.0, -np.pi / 2 - np.pi / 3, 0.0, np.pi - 0.2, np.pi / 4])
FINGER_OPEN = 0.04
