"""The paper's published continuous model (Neves & Angélico, eqs. 20–22), for tests only.

Per axis on [wheel speed, angle, rate] with the PWM duty as input.
"""

import numpy as np

A_R = np.array([[-52.1139, -21.9599, 0.0], [0.0, 0.0, 1.0], [5.1226, 21.9599, 0.0]])
B_R = np.array([[557.0062], [0.0], [-54.7512]])
A_W = np.array([[-67.5793, -151.8787, 44.9081], [0.0, 0.0, 1.0], [15.6751, 58.3574, -10.4165]])
B_W = np.array([[400.2352], [0.0], [-92.8352]])
