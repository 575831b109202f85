"""Inverse tactile Jacobian and the projection rule (docs/method.md §4)."""
import numpy as np
import pytest

from console.model.jacobian import ALLOWED_ENTRIES, SHAT_NAMES, Projection, j_inv, transform_features

S = np.array([1.0, 2.0, 5.0, 1.5, 2.5, 0.2])  # CoP_x, CoP_y, f, CoC_x, CoC_y, alpha


def test_jinv_switches():
    np.testing.assert_allclose(j_inv(1, 1) @ S, [1.0, 2.0, 5.0, 0.5, 0.5, 0.2])
    np.testing.assert_allclose(j_inv(0, 1) @ S, [1.0, 2.0, 5.0, -1.0, 0.5, 0.2])
    np.testing.assert_allclose(j_inv(1, 0) @ S, [1.0, 2.0, 5.0, 0.5, -2.0, 0.2])
    np.testing.assert_allclose(j_inv(0, 0) @ S, [1.0, 2.0, 5.0, -1.0, -2.0, 0.2])
    for a1 in (0, 1):
        for a2 in (0, 1):
            np.testing.assert_allclose(transform_features(S, a1, a2), j_inv(a1, a2) @ S)
    with pytest.raises(ValueError, match="a1"):
        j_inv(2, 0)


def test_both_switch_mechanisms_give_the_same_motion():
    # ZMP paper: P[ZMP_x, w_y] with a1 = 0;  edge-contact paper: P[CoP_x, w_y]. The signed error
    # G o e_s that drives the w_y row is the same (docs/method.md §4), and so is the y row's.
    from console.law.servo import SIGN_MATRIX

    s_des = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    for zmp, cop, row in ((("ZMP_x", "w_y"), ("CoP_x", "w_y"), 4), (("ZMP_y", "w_x"), ("CoP_y", "w_x"), 3),
                          (("ZMP_x", "x"), ("CoP_x", "x"), 0), (("ZMP_y", "y"), ("CoP_y", "y"), 1)):
        p_zmp, p_cop = Projection.from_entries([zmp]), Projection.from_entries([cop])
        d = s_des - transform_features(S, a1=0, a2=0)
        g_zmp = (p_zmp.matrix * SIGN_MATRIX) @ d
        g_cop = (p_cop.matrix * SIGN_MATRIX) @ d
        np.testing.assert_allclose(g_zmp, g_cop)
        assert g_cop[row] != 0.0


def test_edge_servo_projection():
    P = Projection.from_entries([("CoP_y", "y"), ("f", "z"), ("alpha_z", "w_z")])
    assert P.entries() == [("CoP_y", "y"), ("f", "z"), ("alpha_z", "w_z")]
    np.testing.assert_array_equal(P.active_rows(), [False, True, True, False, False, True])
    assert P.active_features() == ["CoP_y", "f", "alpha_z"]


def test_two_entries_in_one_row_raise_naming_row_and_features():
    P = Projection.from_entries([("CoP_x", "w_y")])
    with pytest.raises(ValueError) as e:
        P.set("ZMP_x", "w_y")
    msg = str(e.value)
    assert "w_y" in msg and "CoP_x" in msg and "ZMP_x" in msg
    assert P.entries() == [("CoP_x", "w_y")]  # refused: nothing changed
    m = np.zeros((6, 6))
    m[0, SHAT_NAMES.index("CoP_x")] = m[0, SHAT_NAMES.index("ZMP_x")] = 1
    with pytest.raises(ValueError, match=r"row x.*CoP_x.*ZMP_x"):
        Projection(m)


def test_one_feature_may_drive_several_rows():
    P = Projection.from_entries([("CoP_x", "x"), ("CoP_x", "w_y")])
    assert P.entries() == [("CoP_x", "x"), ("CoP_x", "w_y")]


def test_only_seed_entries_allowed():
    P = Projection()
    for f, a in ALLOWED_ENTRIES:
        P2 = Projection()
        P2.set(f, a)
    with pytest.raises(ValueError, match="not an entry"):
        P.set("f", "x")
    with pytest.raises(ValueError, match="unknown feature"):
        P.set("force", "z")
    with pytest.raises(ValueError, match="unknown twist"):
        P.set("f", "q")
    with pytest.raises(ValueError, match="binary"):
        Projection(np.full((6, 6), 0.5))


def test_clear_then_set():
    P = Projection.from_entries([("CoP_x", "w_y")])
    P.set("CoP_x", "w_y", False)
    P.set("ZMP_x", "w_y")
    assert P.entries() == [("ZMP_x", "w_y")]
