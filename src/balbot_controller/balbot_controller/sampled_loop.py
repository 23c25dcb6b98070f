"""Linear stability of the sampled-data balance loop (eq. 31 under zero-order hold)."""

import numpy as np
from scipy.linalg import expm


def sampled_loop_radius(model, gain, control_period, lag_time_constant=0.0, delay_samples=0):
    """Spectral radius of the linearised sampled-data loop (< 1: stable upright).

    The plant of eq. 31 with the actuator lag, discretised exactly for a held
    input (zero-order hold), closed with u_k = −K x_{k−n}. Above 1, every
    start but the exact origin leaves the linear regime and ends in a fall or
    in a limit cycle at the torque limits.

    :param model: :class:`~balbot_model.linearization.LinearModel`.
    :param gain: K for u = −Kx, shape (4,).
    :param control_period: T_c [s].
    :param lag_time_constant: first-order actuator lag [s]; 0 for none.
    :param delay_samples: n [-].
    """
    gain = np.asarray(gain, dtype=float).reshape(4)
    if lag_time_constant > 0.0:
        a = np.zeros((5, 5))
        a[:4, :4], a[:4, 4:] = model.A, model.B
        a[4, 4] = -1.0 / lag_time_constant
        b = np.zeros((5, 1))
        b[4, 0] = 1.0 / lag_time_constant
        k = np.append(gain, 0.0)
    else:
        a, b, k = model.A, model.B, gain
    n = a.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n:] = a, b
    discrete = expm(block * control_period)
    ad, bd = discrete[:n, :n], discrete[:n, n:]
    if delay_samples == 0:
        return float(np.max(np.abs(np.linalg.eigvals(ad - bd @ k[None, :]))))
    # State [z, u_{k-n}, ..., u_{k-1}]: the oldest queued command is applied.
    size = n + delay_samples
    loop = np.zeros((size, size))
    loop[:n, :n], loop[:n, n] = ad, bd[:, 0]
    for i in range(delay_samples - 1):
        loop[n + i, n + i + 1] = 1.0
    loop[size - 1, :n] = -k
    return float(np.max(np.abs(np.linalg.eigvals(loop))))
