"""Plane kinematics against a rigid plane of known motion."""

import numpy as np
import pytest

from pipeline.signal.kinematics import pad_motion, plane_fit, plane_motion

TRIANGLE = np.array([[0.05, -0.25], [-0.25, -0.25], [-0.10, -0.61]])
PADS = np.array([[0.871, 0.7275], [0.871, -0.7275], [-1.596, 0.7325], [-1.596, -0.7325]])


def rigid(z, theta, phi, xy):
    """Vertical motion of points of a rigid plane: z - x theta + y phi (right-hand rule)."""
    return z[None, :] - xy[:, :1] * theta[None, :] + xy[:, 1:] * phi[None, :]


@pytest.fixture
def motion():
    t = np.linspace(0, 2, 401)
    return 0.3 * np.sin(2 * np.pi * 3 * t), 0.8 * np.cos(2 * np.pi * 2 * t), -0.5 * np.sin(2 * np.pi * 5 * t)


def test_triangle_recovers_plane_motion_at_any_point(motion):
    z, th, ph = motion
    got = plane_motion(rigid(z, th, ph, TRIANGLE), TRIANGLE, at=(-0.10, -0.37))
    np.testing.assert_allclose(got["pitch"], th, atol=1e-12)
    np.testing.assert_allclose(got["roll"], ph, atol=1e-12)
    np.testing.assert_allclose(got["z"], z + 0.10 * th - 0.37 * ph, atol=1e-12)


def test_nose_down_pitch_sign():
    # front sensor going down, rear going up = positive pitch (about +y, right-hand rule)
    xy = np.array([[1.0, 0.0], [-1.0, 0.5], [-1.0, -0.5]])
    acc = np.array([[-1.0], [1.0], [1.0]])
    got = plane_motion(acc, xy, at=(0.0, 0.0))
    assert got["pitch"][0] == pytest.approx(1.0)
    assert got["roll"][0] == pytest.approx(0.0)


def test_left_up_roll_sign():
    xy = np.array([[0.5, 1.0], [-0.5, 1.0], [0.0, -1.0]])
    acc = np.array([[1.0], [1.0], [-1.0]])
    assert plane_motion(acc, xy, at=(0, 0))["roll"][0] == pytest.approx(1.0)


def test_pads_mean_and_angles(motion):
    z, th, ph = motion
    got = pad_motion(rigid(z, th, ph, PADS), PADS)
    np.testing.assert_allclose(got["pitch"], th, atol=1e-12)
    np.testing.assert_allclose(got["roll"], ph, atol=1e-12)
    # the mean of the four corners is the plane's motion at the pads' centroid
    cx, cy = PADS.mean(axis=0)
    np.testing.assert_allclose(got["z"], z - cx * th + cy * ph, atol=1e-12)


def test_pitch_pattern_from_pads():
    # rig pitch pattern: front +A, rear -A -> theta = -(2A)/wheelbase
    acc = np.array([[1.0], [1.0], [-1.0], [-1.0]])
    got = pad_motion(acc, PADS)
    assert got["pitch"][0] == pytest.approx(-2.0 / (0.871 + 1.596))
    assert got["z"][0] == pytest.approx(0.0)


def test_collinear_sensors_refused():
    xy = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match="collinear"):
        plane_fit(np.zeros((3, 5)), xy)


def test_too_few_sensors_refused():
    with pytest.raises(ValueError, match=">= 3"):
        plane_fit(np.zeros((2, 5)), np.zeros((2, 2)))


def test_operators_are_the_fits_as_row_vectors(motion):
    """Derived channels are fixed combinations of the sensors: operator row @ acc is the fit."""
    from pipeline.signal.kinematics import pad_motion_operator, plane_motion_operator

    z, th, ph = motion
    acc = rigid(z, th, ph, TRIANGLE)
    for part, row in plane_motion_operator(TRIANGLE, (-0.10, -0.37)).items():
        np.testing.assert_allclose(row @ acc, plane_motion(acc, TRIANGLE, (-0.10, -0.37))[part], atol=1e-12)
    acc = rigid(z, th, ph, PADS)
    for part, row in pad_motion_operator(PADS).items():
        np.testing.assert_allclose(row @ acc, pad_motion(acc, PADS)[part], atol=1e-12)
