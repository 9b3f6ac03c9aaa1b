"""Seeded attitude sensors on the truth state: rate gyro, three-axis magnetometer, star tracker.

Each model draws from a numpy ``Generator`` it is handed, in a fixed order, so that the same seed
gives the same samples bit for bit.

- Gyro (paper Eq. 27): omega_meas = omega_BN_B + b + n, n ~ N(0, gyro_noise_std^2) per axis and
  sample; b is constant or, with ``gyro_rw_std`` > 0, a random walk b_k+1 = b_k + gyro_rw_std sqrt(h) n'.
- Magnetometer (Eq. 26): B_meas_B = [BN] B_N + bias + n, n ~ N(0, tam_noise_std^2) per axis.
- Star tracker: sigma_meas = the truth composed with a small rotation whose rotation vector is
  N(0, st_noise_std^2) per axis.
"""

from ..common.attitude import mrp_compose_tuple, mrp_of_rotation_vector, mrp_rotate


def gyro_sample(omega_BN_B, bias_B, noise_std, normals):
    """[rad/s] measured rate (3-tuple) from the true rate, the bias and 3 standard normals."""
    return tuple(omega_BN_B[i] + bias_B[i] + noise_std * normals[i] for i in range(3))


def magnetometer_sample(sigma_BN, B_N, bias_B, noise_std, normals):
    """[T] measured field in B (3-tuple) and the true field in B (3-tuple)."""
    B_B = mrp_rotate(sigma_BN, B_N)
    return tuple(B_B[i] + bias_B[i] + noise_std * normals[i] for i in range(3)), B_B


def star_tracker_sample(sigma_BN, noise_std, normals):
    """[-] measured MRP (3-tuple): the truth rotated by a rotation vector noise_std * normals [rad]."""
    if noise_std == 0.0:
        return tuple(sigma_BN)
    return mrp_compose_tuple(sigma_BN, mrp_of_rotation_vector(
        noise_std * normals[0], noise_std * normals[1], noise_std * normals[2]))
