"""The Jacobian of a robot model's flange by central finite differences of its FK (the check of
``RobotModel.jacobian`` in ``test_robot_ik.py`` and ``test_turned_base.py``)."""

import numpy as np


def numeric_jacobian(robot, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(6, d): linear rows from the positions, angular rows from the skew-symmetric dR/dq R^T."""
    _, R0 = robot.fk_matrix(q)
    J = np.zeros((6, len(q)))
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        pp, Rp = robot.fk_matrix(q + dq)
        pm, Rm = robot.fk_matrix(q - dq)
        J[:3, i] = (pp - pm) / (2 * h)
        W = (Rp - Rm) / (2 * h) @ R0.T  # skew-symmetric angular-velocity matrix
        J[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return J
