"""Numbers printed in the seed team's report excerpt (``shared/seed/report-excerpt.md``).

Section 3.1's table: ten joint vectors, the end effector from their forward kinematics
and from their computer vision (metres, base frame, two decimals as printed). Their mean
FK-against-vision distance was 0.81 m. Many angles are +-1.6, beyond the +-pi/2 limit of
joints 2 to 4: the original simulator clipped them, FK is defined regardless.
"""

from __future__ import annotations

import numpy as np

#: The ten configurations of the excerpt's FK table, rad, shape (10, 4).
FK_TABLE_Q = np.array(
    [
        [1.6, 1.6, 1.6, -1.6],
        [1.6, -1.6, 1.6, 1.6],
        [1.6, 1.6, -1.6, -1.6],
        [-1.6, 1.6, 1.6, -1.6],
        [-1.6, 1.6, -1.6, -1.6],
        [0.8, 1.6, 1.6, -1.6],
        [-0.8, -1.6, -1.6, 1.6],
        [1.0, 1.0, 1.0, -1.0],
        [1.0, 0.3, 1.8, 0.5],
        [-1.0, -1.0, 0.5, 0.5],
    ]
)
#: Their end effector from forward kinematics, m, shape (10, 3).
FK_TABLE_EE = np.array(
    [
        [-0.11, 3.41, 5.5],
        [-0.09, 3.41, 5.5],
        [0.09, -3.41, 5.5],
        [-0.09, -3.41, 5.5],
        [0.11, 3.41, 5.5],
        [2.37, 2.46, 5.5],
        [-2.39, 2.44, 5.5],
        [3.14, 3.1, 6.12],
        [4.04, 4.51, 0.74],
        [4.75, -0.45, 6.62],
    ]
)
#: Their end effector from computer vision, m, shape (10, 3).
FK_TABLE_VISION = np.array(
    [
        [0.16, 3.96, 5.28],
        [0.0, 3.96, 5.28],
        [0.32, -3.4, 5.32],
        [0.04, -3.36, 5.32],
        [0.36, 4.04, 5.32],
        [2.51, 3.36, 5.32],
        [-2.0, 2.68, 5.32],
        [3.12, 4.32, 6.08],
        [4.2, 6.6, 0.16],
        [5.52, -0.44, 6.92],
    ]
)
#: Their reported mean FK-against-vision distance, m.
MEAN_ERROR = 0.81
