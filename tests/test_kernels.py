"""The compiled kernels against Pinocchio and plain numpy references."""
import numpy as np
import pinocchio as pin
import pytest

from console import kernels


def random_rotations(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = [rng.uniform(0, np.pi), 1e-9, 1e-5, np.pi - 1e-3, np.pi - 1e-7][k % 5]
        out.append(axis * angle)
    return out


def test_log3_and_exp3_match_pinocchio():
    got, E = np.zeros(3), np.zeros((3, 3))
    for w in random_rotations(500):
        R = pin.exp3(w)
        kernels.exp3(w, E)
        np.testing.assert_allclose(E, R, atol=1e-12)
        kernels.log3(R, got)
        np.testing.assert_allclose(got, pin.log3(R), atol=1e-7)


def test_det_matches_numpy():
    rng = np.random.default_rng(3)
    for _ in range(20):
        M = rng.normal(size=(6, 6))
        assert kernels._det(M.copy()) == pytest.approx(np.linalg.det(M), rel=1e-10)
    assert kernels._det(np.zeros((6, 6))) == 0.0


def test_damping_and_null_vector():
    rng = np.random.default_rng(4)
    J = rng.normal(size=(6, 7))
    A = rng.normal(size=(7, 7))
    M = A @ A.T + 7 * np.eye(7)
    Minv = np.linalg.inv(M)
    K = np.array([1000.0] * 3 + [50.0] * 3)
    D, n = np.zeros(6), np.zeros(7)
    assert kernels.damping_and_null(J, Minv, K, 0.7, np.ones(7), D, n)
    np.testing.assert_allclose(J @ n, 0.0, atol=1e-10)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    assert n @ np.ones(7) >= 0  # sign follows the previous null vector
    apparent = 1.0 / np.diag(J @ Minv @ J.T)
    np.testing.assert_allclose(D, 2 * 0.7 * np.sqrt(K * apparent))


def test_impedance_torque_matches_numpy():
    rng = np.random.default_rng(5)
    J = rng.normal(size=(6, 7))
    n = np.linalg.svd(J)[2][-1]
    A = np.vstack([J, n])
    p, p_des = rng.normal(size=3), rng.normal(size=3) * 0.01
    R = pin.exp3(rng.normal(size=3))
    R_des = pin.exp3(rng.normal(size=3) * 0.1) @ R
    xdot, K, D = rng.normal(size=6), np.full(6, 100.0), np.full(6, 5.0)
    q, qd, g = rng.normal(size=7), rng.normal(size=7), rng.normal(size=7)
    kn, dn = 20.0 * n, 2.0 * n
    q_lo, q_hi = np.full(7, -0.5), np.full(7, 0.5)
    tau_max = np.full(7, 1e6)
    err, wrench, tau = np.zeros(6), np.zeros(6), np.zeros(7)
    kernels.impedance_torque(p_des + p, R_des, p, R, A, xdot, K, D, 1.5, kn, dn, q, qd, g, True,
                             q_lo, q_hi, 200.0, tau_max, err, wrench, tau)
    e = np.concatenate([p_des, pin.log3(R_des @ R.T)])
    w = K * e - D * xdot
    s = 1.5 - kn @ q - dn @ qd
    want = J.T @ w + g + n * s + 200.0 * (np.clip(q, q_lo, q_hi) - q)
    np.testing.assert_allclose(err, e, atol=1e-12)
    np.testing.assert_allclose(tau, want, atol=1e-9)
    kernels.impedance_torque(p_des + p, R_des, p, R, A, xdot, K, D, 1.5, kn, dn, q, qd, g, True,
                             q_lo, q_hi, 200.0, np.full(7, 0.1), err, wrench, tau)
    assert np.abs(tau).max() <= 0.1 + 1e-15  # saturation


def test_image_moments_flags_bad_cells():
    x, y = np.arange(4.0), np.zeros(4)
    out = np.zeros(10)
    assert kernels.image_moments(np.array([0, 1, np.nan, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 1
    assert kernels.image_moments(np.array([0, 1, np.inf, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 2
    assert kernels.image_moments(np.array([0, 1, -1e-9, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 3
    assert kernels.image_moments(np.array([0, 1, 3.0, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 0
    assert out[0] == 4.0 and out[1] == pytest.approx((1 + 6) / 4) and out[3] == pytest.approx(1.5)


def test_sensor_effects():
    x = np.array([0.0, 0.01, 1.0, 2.5, 10.0, np.nan, np.inf])
    sens = np.ones(7)
    out = np.zeros(7)
    kernels.sensor_effects(x.copy(), sens, 2.32, 2.9, np.zeros(7), np.zeros(7), 0.02, out)
    assert out[0] == 0.0 and out[1] == 0.0  # below the threshold
    assert out[2] == 1.0  # linear below the knee
    assert 2.32 < out[3] < 2.5 and out[4] < 2.9 and out[4] > 2.89  # saturating
    assert out[5] == 0.0 and out[6] == pytest.approx(2.9)
