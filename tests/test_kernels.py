"""Each compiled kernel against the numpy reference beside it (and Pinocchio where it applies)."""
import numpy as np
import pinocchio as pin
import pytest

from console.model import features, so3

from console.law import impedance, servo
from console.model import jacobian
from console.model.jacobian import Projection
from console.law.servo import SIGN_MATRIX


def random_rotations(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = [rng.uniform(0, np.pi), 1e-9, 1e-5, np.pi - 1e-3, np.pi - 1e-7][k % 5]
        out.append(axis * angle)
    return out


def test_log3_and_exp3_match_pinocchio_and_reference():
    got, E = np.zeros(3), np.zeros((3, 3))
    for k, w in enumerate(random_rotations(500)):
        R = pin.exp3(w)
        so3.exp3(w, E)
        np.testing.assert_allclose(E, R, atol=1e-12)
        np.testing.assert_allclose(so3.exp3_ref(w), R, atol=1e-12)
        so3.log3(R, got)
        np.testing.assert_allclose(got, pin.log3(R), atol=1e-7)
        if k % 5 in (0, 1, 2):  # the reference is not meant for angles near pi
            np.testing.assert_allclose(so3.log3_ref(R), pin.log3(R), atol=1e-9)


def test_impedance_kernel_matches_reference():
    rng = np.random.default_rng(5)
    J = rng.normal(size=(6, 7))
    p, p_des = rng.normal(size=3), rng.normal(size=3) * 0.01
    R = pin.exp3(rng.normal(size=3))
    R_des = pin.exp3(rng.normal(size=3) * 0.1) @ R
    xdot, K = rng.normal(size=6), np.full(6, 100.0)
    A = rng.normal(size=(6, 6))
    D = A @ A.T
    Nt = rng.normal(size=(7, 7))
    q, qd, g, q_post = rng.normal(size=7), rng.normal(size=7), rng.normal(size=7), rng.normal(size=7)
    q_lo, q_hi = np.full(7, -0.5), np.full(7, 0.5)
    err, wrench, tau0, tau = np.zeros(6), np.zeros(6), np.zeros(7), np.zeros(7)
    for tau_max in (np.full(7, 1e6), np.full(7, 0.1)):  # free, then saturated
        impedance.impedance_torque(p_des + p, R_des, p, R, J, xdot, K, D, Nt, q_post, 20.0, 2.0, q, qd, g,
                                   True, q_lo, q_hi, 200.0, tau_max, err, wrench, tau0, tau, np.zeros((3, 3)))
        want = impedance.impedance_torque_ref(p_des + p, R_des, p, R, J, xdot, K, D, Nt, q_post, 20.0, 2.0,
                                              q, qd, g, q_lo, q_hi, 200.0, tau_max)
        np.testing.assert_allclose(tau, want, atol=1e-9)
    assert np.abs(tau).max() <= 0.1 + 1e-15


def test_image_moments_kernel_matches_reference():
    rng = np.random.default_rng(7)
    x, y = (np.asarray(a, float).ravel() for a in (features.WTS0614.x_mm, features.WTS0614.y_mm))
    out = np.zeros(10)
    for _ in range(50):
        p = np.clip(rng.normal(0.1, 0.5, size=84), 0.0, None)
        assert features.image_moments(p, x, y, 3.4**2 / 12, 0.05, 0.05, out) == 0
        np.testing.assert_allclose(out, features.image_moments_ref(p, x, y, 3.4**2 / 12, 0.05, 0.05), atol=1e-9)


def test_image_moments_flags_bad_cells():
    x, y = np.arange(4.0), np.zeros(4)
    out = np.zeros(10)
    assert features.image_moments(np.array([0, 1, np.nan, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 1
    assert features.image_moments(np.array([0, 1, np.inf, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 2
    assert features.image_moments(np.array([0, 1, -1e-9, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 3
    assert features.image_moments(np.array([0, 1, 3.0, 0.0]), x, y, 1.0, 0.1, 0.0, out) == 0
    assert out[0] == 4.0 and out[1] == pytest.approx((1 + 6) / 4) and out[3] == pytest.approx(1.5)


def test_servo_kernel_matches_reference_without_limits():
    rng = np.random.default_rng(9)
    P = Projection.from_entries([("CoP_y", "y"), ("f", "z"), ("alpha_z", "w_z"), ("ZMP_x", "w_y")])
    m = P.matrix.astype(float)
    Sg = m * SIGN_MATRIX
    active = m.any(axis=1)
    kp, ki = np.array([0.3, 0.3, 0.6, 0.004, 0.004, 0.2]), np.array([0.5, 0.5, 6.0, 0.01, 0.01, 0.5])
    to_si = np.array([1e-3, 1e-3, 1e-3, 1.0, 1.0, 1.0])
    R = pin.exp3(rng.normal(size=3))
    p = rng.normal(size=3)
    ref_p, ref_R = p + 1e-4 * rng.normal(size=3), pin.exp3(1e-3 * rng.normal(size=3)) @ R
    d = rng.normal(size=6) * 0.1
    i1, i2 = np.zeros(6), np.zeros(6)
    e_s, u_s = np.zeros(6), np.zeros(6)
    want = servo.servo_step_ref(d, m, Sg, active, kp, ki, 0.01, to_si, p, R, ref_p.copy(), ref_R.copy(), i2)
    kp_ref, kR_ref = ref_p.copy(), ref_R.copy()
    servo.servo_step(d, m, Sg, active, np.zeros(6, dtype=bool), kp, ki, 0.01, to_si, p, R, kp_ref, kR_ref, i1, False,
                     1.0, 10.0, 1.0, 10.0, 1e3, e_s, u_s)  # limits far away
    np.testing.assert_allclose(e_s, want[0], atol=1e-12)
    np.testing.assert_allclose(u_s, want[1], atol=1e-12)
    np.testing.assert_allclose(kp_ref, want[2], atol=1e-12)
    np.testing.assert_allclose(kR_ref, want[3], atol=1e-12)
    np.testing.assert_allclose(i1, i2, atol=1e-15)


def test_feature_error_kernel_matches_reference():
    """The servo's error on P's columns: the alpha_z column modulo pi (an edge at 1.50 rad is
    3.05 - pi = -0.092 rad from one measured at -1.55 rad, docs/method.md §3), unused columns 0 even when NaN,
    and a used column that is not finite flagged."""
    rng = np.random.default_rng(11)
    d = np.zeros(6)
    for _ in range(300):
        s_hat, s_des = rng.normal(size=6) * 3.0, rng.normal(size=6) * 3.0
        used = rng.random(6) < 0.5
        s_des[~used & (rng.random(6) < 0.5)] = np.nan  # a setpoint P does not read may be NaN
        assert servo.feature_error_kernel(s_hat, s_des, used, d)
        np.testing.assert_allclose(d, servo.feature_error_ref(s_hat, s_des, used), atol=1e-12)
    s_hat, s_des, used = np.zeros(6), np.zeros(6), np.zeros(6, dtype=bool)
    used[5], s_des[5], s_hat[5] = True, 1.50, -1.55
    assert servo.feature_error_kernel(s_hat, s_des, used, d)
    assert d[5] == pytest.approx(3.05 - np.pi, abs=1e-12) and not d[:5].any()
    for bad in (np.nan, np.inf):
        s_des[5] = bad
        assert not servo.feature_error_kernel(s_hat, s_des, used, d)
    e = np.random.default_rng(13).uniform(-10.0, 10.0, 500)
    np.testing.assert_allclose([jacobian.wrap_angle(v) for v in e], jacobian.wrap_angle_error(e), atol=1e-12)


def test_history_row_writer_matches_numpy():
    """``History.add``'s compiled row: every column as numpy writes it, the CoP in {g} as
    p + R (CoP_x, CoP_y, 0) mm, NaN without contact."""
    from console.runtime.history import History

    rng = np.random.default_rng(12)
    h = History(8)
    rows = []
    for k in range(8):
        R = pin.exp3(rng.normal(size=3))
        row = (0.01 * k, rng.normal(size=6), rng.normal(size=6), rng.random(6) < 0.5, k % 4, k % 3, k % 2 == 0,
               rng.normal(size=3), R, rng.normal(size=6), float(rng.normal()))
        h.add(*row)
        rows.append(row)
    for i, (t, s_hat, s_des, active, phase, step, contact, p, R, s, f_imp) in enumerate(rows):
        assert h.t[i] == t and h.phase[i] == phase and h.step[i] == step and h.contact[i] == contact
        for col, want in ((h.s_hat, s_hat), (h.s_des, s_des), (h.active, active), (h.p, p), (h.R, R), (h.s, s)):
            np.testing.assert_array_equal(col[i], want)
        assert h.f_imp[i] == f_imp
        cop = p + R @ np.array([s[0], s[1], 0.0]) * 1e-3 if contact else np.full(3, np.nan)
        np.testing.assert_allclose(h.cop_g[i], cop, atol=1e-15)
    assert h.n == 8


def test_chain_kinematics_match_pinocchio():
    """console/model/chain.py: pose and LOCAL_WORLD_ALIGNED Jacobian of {s} equal Pinocchio's, over the
    joint ranges; the loop's kinematics use it."""
    from console.model import chain, robot

    m = robot.controller_model()
    d = m.createData()
    fid = m.getFrameId(robot.SENSOR_FRAME)
    ch = chain.SerialChain.from_model(m, fid)
    T, p, R, J = np.zeros((7, 4, 4)), np.zeros(3), np.zeros((3, 3)), np.zeros((6, 7))
    rng = np.random.default_rng(3)
    for _ in range(300):
        q = rng.uniform(robot.Q_MIN, robot.Q_MAX)
        chain.fk_jacobian(q, ch.M, ch.M_s, T, p, R, J)
        p0, R0, J0 = chain.fk_jacobian_ref(m, d, fid, q)
        np.testing.assert_allclose(p, p0, atol=1e-12)
        np.testing.assert_allclose(R, R0, atol=1e-12)
        np.testing.assert_allclose(J, J0, atol=1e-12)
    imp = impedance.CartesianImpedance(m, robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN, robot.Q_MAX, robot.Q_HOME)
    assert imp._chain is not None
    qd = rng.normal(size=7)
    k = imp.kinematics(q, qd)
    np.testing.assert_allclose(k.xdot, J0 @ qd, atol=1e-12)


def test_chain_refuses_other_joints():
    from console.model import chain

    m = pin.buildSampleModelManipulator()  # revolute joints about other axes
    with pytest.raises(ValueError, match="revolute-z"):
        chain.SerialChain.from_model(m, m.nframes - 1)


def test_safety_check_agrees_with_its_description():
    """console/law/safety.py: the compiled per-tick check fails exactly when the numpy description
    names a violated limit, NaN included."""
    from console.model import robot
    from console.law.safety import SafetyLimits, SafetyMonitor

    mon = SafetyMonitor(SafetyLimits(max_force_n=20.0), robot.Q_MIN.copy(), robot.Q_MAX.copy(), robot.QD_MAX.copy())
    rng = np.random.default_rng(2)
    seen = set()
    for k in range(3000):
        q = rng.uniform(robot.Q_MIN - 0.1, robot.Q_MAX + 0.1) if k % 3 == 0 else rng.uniform(robot.Q_MIN * 0.9, robot.Q_MAX * 0.9)
        p = rng.uniform([0.1, -0.6, 0.0], [1.0, 0.6, 0.9]) if k % 4 == 0 else np.array([0.5, 0.0, 0.3])
        force = float(rng.uniform(0, 30)) if k % 5 == 0 else 3.0
        qd = rng.normal(size=7) * (3.0 if k % 7 == 0 else 0.1)
        if k % 50 == 0:
            (q if k % 100 else qd)[k % 7] = np.nan
        why = mon.violation(q, p, force, qd if k % 2 else None)
        want = mon._describe(q, p, force, qd if k % 2 else None)
        assert why == want
        seen.add(why.split(" ")[0] if why else "")
    assert {"", "force", "sensor", "joint", "non-finite"} <= seen


def test_damping_and_projector_pseudo_inverse_matches_numpy_pinv():
    """console/law/impedance.py: Lambda from one eigh equals numpy's pinv (hermitian), also at a
    singular posture, and D and N^T follow."""
    from console.model import robot

    m = robot.controller_model()
    d = m.createData()
    imp = impedance.CartesianImpedance(m, robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN, robot.Q_MAX, robot.Q_HOME)
    rng = np.random.default_rng(4)
    lower = np.tril_indices(7, -1)
    for k in range(40):
        q = np.zeros(7) if k == 0 else rng.uniform(robot.Q_MIN, robot.Q_MAX)  # q = 0: stretched out, singular
        J = imp.kinematics(q, np.zeros(7)).J
        Minv = pin.computeMinverse(m, d, q)
        Minv[lower] = Minv.T[lower]
        D, Nt, Lam = impedance.damping_and_projector(J, Minv, imp.K, 0.7)
        A = J @ Minv @ J.T
        Lam_ref = np.linalg.pinv(A, hermitian=True)
        np.testing.assert_allclose(Lam, Lam_ref, atol=1e-9 * np.abs(Lam_ref).max())
        np.testing.assert_allclose(Nt, np.eye(7) - J.T @ Lam_ref @ J @ Minv, atol=1e-9)
        assert np.isfinite(D).all() and np.allclose(D, D.T, atol=1e-9)


def test_fast_exp_within_one_ulp_of_math_exp():
    """console/model/fastexp.py: the vectorised exp against the C library's, over its domain, at
    its edges (0 below -708, NaN stays NaN) and in chunks shorter than the array."""
    import math

    from console.model import fastexp

    rng = np.random.default_rng(12)
    x = np.concatenate([-rng.uniform(0, 708, 5000), rng.uniform(-1, 1, 2000), rng.uniform(0, 709, 500),
                        -np.logspace(-300, 2, 200), [0.0, -0.0, -708.0, 709.0, -708.5, -1e4, -np.inf, np.nan]])
    out, bits = np.zeros(x.size), np.zeros(333, dtype=np.int64)
    fastexp.exp_into(x, out, bits)
    want = np.array([math.exp(v) if v >= -708.0 else 0.0 for v in x[:-1]] + [np.nan])
    ok = np.isfinite(want) & (want > 0)
    assert (np.abs(out[ok] - want[ok]) <= np.spacing(want[ok])).all()  # within one ulp
    assert (out[x < -708.0] == 0.0).all() and np.isnan(out[-1])
    np.testing.assert_allclose(fastexp.exp_ref(x[:-1]), want[:-1], rtol=4e-16, atol=0)


def _layout_inputs(lay, rng):
    """Readings of ``lay`` for the kernel tests: random sparse and dense, every taxel saturated,
    nothing, one taxel, one row, a smooth blob (in the layout's unit, inversion applied)."""
    lo, hi = lay.value_range
    n = lay.n_taxels
    P = lay.positions_mm
    grey = [rng.uniform(0, 1, n) * (rng.random(n) < 0.3), rng.uniform(0, 1, n), np.ones(n), np.zeros(n),
            np.eye(n)[n // 2] * 0.7, (np.abs(P[:, 1] - P[:, 1].min()) < 1e-9) * 0.5,
            0.9 * np.exp(-((P - P.mean(axis=0) - 1.3) ** 2).sum(axis=1) / (2 * 3.0**2)),
            rng.uniform(-0.2, 1.2, n)]  # out of range too: clipped
    for g in grey:
        r = g * (hi - lo)
        yield ((hi - r) if lay.inverted else (lo + r)).reshape(lay.shape)


@pytest.mark.parametrize("pixel", [2.5, 1.0, 0.5])
def test_gaussian_image_kernel_matches_reference_on_every_layout(pixel):
    """console/model/gaussian_image.py: the compiled image (pressed taxels only, vectorised exp,
    one BLAS product) and barycentre equal the plain numpy formulas to round-off, on every
    shipped layout (static/layouts/), for random and structured readings."""
    from console.model.gaussian_image import GaussianImageParams, GaussianImager
    from console.model.layout import layout_names, load_layout

    rng = np.random.default_rng(13)
    names = layout_names()
    assert len(names) >= 3
    out = np.zeros(3)
    for name in names:
        lay = load_layout(name)
        im = GaussianImager(lay, GaussianImageParams(pixel_mm=pixel))
        d = np.linalg.norm(lay.positions_mm[:, None] - lay.positions_mm[None], axis=-1)
        for r in _layout_inputs(lay, rng):
            img = im.image(r)
            want = im.image_ref(r)
            np.testing.assert_allclose(img, want, rtol=1e-12, atol=1e-11, err_msg=name)
            grey = lay.grey(r)
            assert im.n_pressed == np.count_nonzero(grey)
            np.testing.assert_array_equal(im.grey, grey)
            np.testing.assert_allclose(im.sigma, im.sigma0 + (im.neighbour_weights * d / 255.0) @ grey,
                                       rtol=1e-13, atol=0)
            np.testing.assert_allclose(im.barycentre(img, out), im.barycentre_ref(img), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(im.features(r, out), im.barycentre_ref(want), rtol=1e-10, atol=1e-10)


def test_gravity_kernel_matches_pinocchio():
    """console/model/chain.py: g(q) from the chain's transforms equals Pinocchio's
    computeGeneralizedGravity over the joint ranges."""
    from console.model import chain, robot

    m = robot.controller_model()
    d = m.createData()
    ch = chain.SerialChain.from_model(m, m.getFrameId(robot.SENSOR_FRAME))
    T, p, R, J, g = np.zeros((7, 4, 4)), np.zeros(3), np.zeros((3, 3)), np.zeros((6, 7)), np.zeros(7)
    rng = np.random.default_rng(14)
    for _ in range(300):
        q = rng.uniform(robot.Q_MIN, robot.Q_MAX)
        chain.fk_jacobian(q, ch.M, ch.M_s, T, p, R, J)
        chain.gravity_torque(T, ch.mass_com, ch.gravity, g)
        np.testing.assert_allclose(g, chain.gravity_torque_ref(m, d, q), rtol=0, atol=1e-11)


def test_jacobi_eigh_matches_numpy():
    """console/model/symeig.py: eigenvalues equal LAPACK's to round-off of the largest, the
    vectors are orthonormal and rebuild the matrix; well and ill conditioned, singular,
    repeated and indefinite spectra, 6 x 6 and 7 x 7."""
    from console.model import symeig

    rng = np.random.default_rng(15)
    for k in range(500):
        n = 7 if k % 4 == 0 else 6
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        lam = [rng.uniform(0.1, 10, n), 10.0 ** rng.uniform(-12, 3, n), np.r_[0.0, 0.0, rng.uniform(1, 2, n - 2)],
               np.r_[np.ones(3), rng.uniform(1, 2, n - 3)], rng.normal(size=n)][k % 5]
        A = (Q * lam) @ Q.T
        A = 0.5 * (A + A.T)
        w, V = np.zeros(n), np.zeros((n, n))
        symeig.jacobi_eigh(A.copy(), w, V)
        w0, _ = symeig.jacobi_eigh_ref(A)
        scale = np.abs(w0).max()
        np.testing.assert_allclose(w, w0, rtol=0, atol=1e-14 * scale)
        np.testing.assert_allclose(V.T @ V, np.eye(n), rtol=0, atol=1e-14)
        np.testing.assert_allclose((V * w) @ V.T, A, rtol=0, atol=1e-14 * scale)
    w, V = np.zeros(3), np.zeros((3, 3))
    symeig.jacobi_eigh(np.diag([3.0, 1.0, 2.0]), w, V)  # already diagonal: sorted, no rotation
    np.testing.assert_array_equal(w, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(np.abs(V), [[0, 0, 1], [1, 0, 0], [0, 1, 0]])


def test_damping_and_projector_kernel_matches_numpy():
    """console/law/impedance.py: the compiled D, N^T and Lambda (Jacobi, upper triangle of M^-1)
    equal the numpy ones, at random postures and at the singular stretched-out one."""
    from console.model import robot

    m = robot.controller_model()
    d = m.createData()
    imp = impedance.CartesianImpedance(m, robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN, robot.Q_MAX, robot.Q_HOME)
    rng = np.random.default_rng(16)
    lower = np.tril_indices(7, -1)
    D, Nt, Lam = np.zeros((6, 6)), np.zeros((7, 7)), np.zeros((6, 6))
    work = (np.zeros((6, 7)), np.zeros((6, 7)), np.zeros((6, 6)), np.zeros((6, 6)), np.zeros(6), np.zeros(6))
    for k in range(60):
        q = np.zeros(7) if k == 0 else rng.uniform(robot.Q_MIN, robot.Q_MAX)
        K = np.r_[np.full(3, rng.uniform(50, 5000)), np.full(3, rng.uniform(2, 300))]
        J = imp.kinematics(q, np.zeros(7)).J
        Minv = pin.computeMinverse(m, d, q)
        impedance.damping_and_projector_kernel(J, Minv, K, 0.7, D, Nt, Lam, *work)  # upper triangle only
        Minv[lower] = Minv.T[lower]
        D0, Nt0, Lam0 = impedance.damping_and_projector(J, Minv, K, 0.7)
        # round-off grows with the conditioning of J M^-1 J^T (both sides are equally exposed);
        # the singular posture: pseudo-inverse, as the existing pinv test's tolerance
        w = np.linalg.eigvalsh(J @ Minv @ J.T)
        tol = 1e-9 if k == 0 else 100 * np.finfo(float).eps * w[-1] / w[0]
        np.testing.assert_allclose(Lam, Lam0, rtol=0, atol=tol * np.abs(Lam0).max())
        np.testing.assert_allclose(D, D0, rtol=0, atol=tol * np.abs(D0).max())
        np.testing.assert_allclose(Nt, Nt0, rtol=0, atol=max(tol, 1e-12) * np.abs(Nt0).max())


def test_impedance_tick_matches_reference():
    """console/law/impedance.py: one compiled tick (packed buffers, gravity from the chain)
    equals the numpy reference of eq. 1 with Pinocchio's kinematics and gravity, with and
    without gravity, near the limits, saturated, and after the posture is changed."""
    from console.model import chain, robot

    m = robot.controller_model()
    d = m.createData()
    fid = m.getFrameId(robot.SENSOR_FRAME)
    rng = np.random.default_rng(17)
    for gravity in (True, False):
        imp = impedance.CartesianImpedance(m, robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN, robot.Q_MAX,
                                           robot.Q_HOME, impedance.ImpedanceParams(gravity=gravity))
        pin_path = impedance.CartesianImpedance(m, robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN, robot.Q_MAX,
                                                robot.Q_HOME, impedance.ImpedanceParams(gravity=gravity))
        pin_path._chain = None  # the same law through Pinocchio
        for k in range(200):
            q = rng.uniform(robot.Q_MIN, robot.Q_MAX)
            if k % 5 == 0:
                q = robot.Q_MIN + rng.uniform(0.0, 0.2, 7)  # inside the limit springs' margin
            qd = rng.normal(size=7)
            if k == 100:
                imp.q_posture = pin_path.q_posture = rng.uniform(robot.Q_MIN, robot.Q_MAX)
            if k == 150:
                imp.tau_max = pin_path.tau_max = np.full(7, 2.0)  # saturated from here on
            kin = imp.kinematics(q, qd)
            p_des = kin.p + rng.normal(size=3) * 0.01
            R_des = pin.exp3(rng.normal(size=3) * 0.1) @ kin.R
            tau = imp.torque(q, qd, p_des, R_des).copy()
            pin_path.kinematics(q, qd)
            np.testing.assert_allclose(tau, pin_path.torque(q, qd, p_des, R_des), rtol=0, atol=1e-9)
            p, R, J = chain.fk_jacobian_ref(m, d, fid, q)
            g = chain.gravity_torque_ref(m, d, q) if gravity else np.zeros(7)
            want = impedance.impedance_torque_ref(p_des, R_des, p, R, J, J @ qd, imp.K, imp.D, imp.Nt, imp.q_posture,
                                                  imp.params.k_null, imp.params.d_null, q, qd, g, imp.q_min + 0.15,
                                                  imp.q_max - 0.15, imp.params.k_limit, imp.tau_max)
            np.testing.assert_allclose(tau, want, rtol=0, atol=1e-9)
            np.testing.assert_allclose(kin.xdot, J @ qd, rtol=0, atol=1e-12)
        assert np.abs(tau).max() <= 2.0


def test_warm_ups_run():
    """Every module's warm_up (called before a paced loop starts) runs its kernels without error."""
    from console.model import chain, fastexp, gaussian_image, symeig

    from console.runtime import history

    for mod in (fastexp, symeig, chain, gaussian_image, impedance, so3, servo, history):
        mod.warm_up()


def test_impedance_tick_allocates_no_python_objects():
    """console/law/impedance.py: 400 ticks of kinematics and torque (20 refreshes of damping and
    projector among them) leave no Python allocation behind and peak below one M^-1 copy or two."""
    import tracemalloc

    from console.model import robot

    imp = impedance.CartesianImpedance(robot.controller_model(), robot.SENSOR_FRAME, robot.TAU_MAX, robot.Q_MIN,
                                       robot.Q_MAX, robot.Q_HOME)
    q, qd = robot.Q_HOME + 0.02, np.full(7, 0.01)
    k = imp.kinematics(q, qd)
    p, R = k.p.copy(), k.R.copy()
    for _ in range(40):
        imp.kinematics(q, qd)
        imp.torque(q, qd, p, R)
    tracemalloc.start()
    for _ in range(400):
        imp.kinematics(q, qd)
        imp.torque(q, qd, p, R)
    size, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert size < 1000 and peak < 4000  # computeMinverse returns a 7 x 7 copy (392 bytes) per refresh
