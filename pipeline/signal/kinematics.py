"""Rigid-plane kinematics from vertical accelerometers (triangles, rig pads).

Vehicle coordinates (Dynosoft contract): origin at the sprung-mass centre of
gravity, x forward, y left, z up. Rotations follow the right-hand rule, pitch
theta about +y and roll phi about +x, so a point (x, y) of a rigid plane moves
vertically by::

    z(x, y) = z0 - x * theta + y * phi        (small angles)

(positive pitch = nose down, positive roll = left side up). Fitting
``a_z(x, y) = a0 + x * s_x + y * s_y`` to the sensors therefore gives the pitch
angular acceleration ``-s_x`` and the roll angular acceleration ``+s_y`` in
rad/s^2 (contract, "The channels of this study"). Three sensors determine the
plane exactly; four pads give the least-squares plane.
"""

from __future__ import annotations

import functools

import numpy as np


def plane_operator(xy: np.ndarray) -> np.ndarray:
    """The (3, n_sensors) matrix P with ``(a0, s_x, s_y) = P @ acc`` (see :func:`plane_fit`).

    The fit is linear in the accelerations, so every derived channel is a fixed
    combination of the sensors' signals: a row vector times ``acc``. (Read
    only: the same sensor layout, run after run, gives the same matrix.)
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1:] != (2,) or xy.shape[0] < 3:
        raise ValueError(f"need >= 3 sensors with (x, y) positions; got xy {xy.shape}")
    return _plane_operator(tuple(map(tuple, xy.tolist())))


@functools.lru_cache(maxsize=256)
def _plane_operator(xy: tuple[tuple[float, float], ...]) -> np.ndarray:
    design = np.column_stack([np.ones(len(xy)), np.array(xy)])
    if np.linalg.matrix_rank(design) < 3:
        raise ValueError(f"sensor positions {[list(p) for p in xy]} are collinear: the plane's tilt is undetermined")
    p = np.linalg.pinv(design)  # exact for 3 sensors, least squares for more
    p.setflags(write=False)
    return p


def plane_fit(acc: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit ``a = a0 + x s_x + y s_y`` at every sample.

    Parameters
    ----------
    acc : (n_sensors, n_samples) vertical accelerations, m/s^2.
    xy : (n_sensors, 2) sensor positions x, y in m.

    Returns ``(a0, s_x, s_y)``, each (n_samples,): m/s^2, (m/s^2)/m, (m/s^2)/m.
    """
    acc = np.asarray(acc, dtype=float)
    xy = np.asarray(xy, dtype=float)
    if acc.ndim != 2 or xy.shape != (acc.shape[0], 2) or acc.shape[0] < 3:
        raise ValueError(f"need >= 3 sensors with (x, y) positions; got acc {acc.shape}, xy {xy.shape}")
    coef = plane_operator(xy) @ acc
    return coef[0], coef[1], coef[2]


def plane_motion_operator(xy: np.ndarray, at: tuple[float, float]) -> dict[str, np.ndarray]:
    """Rows r with ``plane_motion(acc, xy, at)[part] == r @ acc``: ``z``, ``pitch``, ``roll``."""
    p = plane_operator(xy)
    return {"z": p[0] + at[0] * p[1] + at[1] * p[2], "pitch": -p[1], "roll": p[2]}


def pad_motion_operator(xy: np.ndarray) -> dict[str, np.ndarray]:
    """Rows r with ``pad_motion(acc, xy)[part] == r @ acc``: ``z`` (the mean), ``pitch``, ``roll``."""
    p = plane_operator(xy)
    return {"z": np.full(len(p[0]), 1.0 / len(p[0])), "pitch": -p[1], "roll": p[2]}


def plane_motion(acc: np.ndarray, xy: np.ndarray, at: tuple[float, float]) -> dict[str, np.ndarray]:
    """Vertical acceleration at point ``at`` (m/s^2) and pitch/roll angular accelerations (rad/s^2)."""
    a0, sx, sy = plane_fit(acc, xy)
    return {"z": a0 + at[0] * sx + at[1] * sy, "pitch": -sx, "roll": sy}


def pad_motion(acc: np.ndarray, xy: np.ndarray) -> dict[str, np.ndarray]:
    """Rig input from the four pads: mean vertical (m/s^2), pitch and roll (rad/s^2).

    ``acc`` is (4, n) for the corners, ``xy`` their (x, y). The vertical input
    is the plain mean of the four pads (the heave input); the angles come from
    the least-squares plane through them.
    """
    _, sx, sy = plane_fit(acc, xy)
    return {"z": np.mean(acc, axis=0), "pitch": -sx, "roll": sy}
