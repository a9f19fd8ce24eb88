"""Bridging, interpolation and the constant-velocity Kalman filter (§V C)."""

from __future__ import annotations

import numpy as np
import pytest

from fishmocap.errors import NoFishError
from fishmocap.retarget.smoothing import (
    ConstantVelocityKalman,
    KalmanParams,
    SmoothingError,
    bridge_untracked,
    interpolate_frames,
    kalman_smooth,
)


def _roughness(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.diff(x, 2, axis=0) ** 2)))


def test_zero_measurement_noise_is_identity(rng):
    z = rng.normal(size=(50, 3)).cumsum(0)
    out = kalman_smooth(z, dt=1 / 30, process_noise=5.0, measurement_noise=0.0)
    np.testing.assert_allclose(out, z, atol=1e-12)
    out = kalman_smooth(z, dt=1 / 30, process_noise=0.0, measurement_noise=0.0)
    np.testing.assert_allclose(out, z, atol=1e-12)


@pytest.mark.parametrize("backward", [False, True])
def test_noise_free_constant_velocity_converges_to_identity(backward):
    t = np.arange(120) / 30.0
    z = np.stack([3.0 + 40.0 * t, -2.0 - 7.0 * t], 1)
    out = kalman_smooth(z, dt=1 / 30, process_noise=1.0, measurement_noise=0.5, backward=backward)
    np.testing.assert_allclose(out[60:], z[60:], atol=1e-3)


@pytest.mark.parametrize("backward", [False, True])
def test_noisy_input_gets_smoother_and_closer_to_truth(rng, backward):
    t = np.arange(300) / 30.0
    truth = np.stack([0.4 * np.sin(2 * np.pi * 0.5 * t), 50 * t], 1)
    noisy = truth + rng.normal(scale=[0.05, 1.0], size=truth.shape)
    out = kalman_smooth(
        noisy, dt=1 / 30, process_noise=[5.0, 5.0], measurement_noise=[0.05, 1.0], backward=backward
    )
    for d in range(2):
        # frame-to-frame jitter (second differences of the error) at least halved
        assert _roughness(out[:, d] - truth[:, d]) < 0.5 * _roughness(noisy[:, d] - truth[:, d])
        err_out = np.sqrt(np.mean((out[30:, d] - truth[30:, d]) ** 2))
        err_in = np.sqrt(np.mean((noisy[30:, d] - truth[30:, d]) ** 2))
        assert err_out < err_in


def test_rts_removes_the_causal_lag():
    t = np.arange(200) / 30.0
    truth = np.sin(2 * np.pi * 1.0 * t)[:, None]
    fwd = kalman_smooth(truth, dt=1 / 30, process_noise=20.0, measurement_noise=0.1)
    rts = kalman_smooth(truth, dt=1 / 30, process_noise=20.0, measurement_noise=0.1, backward=True)
    e_f = np.abs(fwd[50:] - truth[50:]).max()
    e_r = np.abs(rts[50:-5] - truth[50:-5]).max()
    assert e_r < 0.5 * e_f


def test_streaming_filter_equals_batch(rng):
    z = rng.normal(size=(30, 4)).cumsum(0)
    kf = ConstantVelocityKalman(4, dt=0.04, process_noise=3.0, measurement_noise=0.7)
    stream = np.array([kf.step(row) for row in z])
    np.testing.assert_allclose(stream, kalman_smooth(z, dt=0.04, process_noise=3.0, measurement_noise=0.7))


def test_bridge_interpolates_short_gaps_and_holds_long_ones():
    v = np.arange(12, dtype=float)[:, None] * [1.0, 10.0] + 5.0
    tracked = np.array([0, 1, 1, 0, 0, 1, 1, 0, 0, 0, 1, 0], bool)
    out = bridge_untracked(np.where(tracked[:, None], v, 0.0), tracked, max_gap=2)
    np.testing.assert_allclose(out[0], v[1])  # leading: first tracked
    np.testing.assert_allclose(out[3:5], v[3:5])  # short gap: linear = truth here
    np.testing.assert_allclose(out[7:10], np.tile(v[6], (3, 1)))  # long gap: held
    np.testing.assert_allclose(out[11], v[10])  # trailing: held
    np.testing.assert_allclose(out[tracked], v[tracked])
    with pytest.raises(NoFishError):
        bridge_untracked(v, np.zeros(12, bool), max_gap=2)
    with pytest.raises(SmoothingError, match="tracked"):
        bridge_untracked(v, np.ones(3, bool), max_gap=2)


def test_interpolate_frames_counts_and_values():
    v = np.array([[0.0, 1.0], [6.0, -5.0], [12.0, 1.0]])
    out, pos = interpolate_frames(v, 5)
    assert out.shape == (13, 2)
    np.testing.assert_allclose(pos, np.arange(13) / 6)
    np.testing.assert_allclose(out[:, 0], np.arange(13.0))
    np.testing.assert_allclose(out[::6], v)
    out0, pos0 = interpolate_frames(v, 0)
    np.testing.assert_allclose(out0, v)
    single, _ = interpolate_frames(v[:1], 5)
    np.testing.assert_allclose(single, v[:1])


def test_kalman_params_validated():
    with pytest.raises(SmoothingError, match="angle_noise"):
        KalmanParams(angle_noise=-1.0)
    with pytest.raises(SmoothingError, match="dt"):
        ConstantVelocityKalman(2, dt=0.0, process_noise=1.0, measurement_noise=1.0)
