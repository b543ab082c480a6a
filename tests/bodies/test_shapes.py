"""Body models against docs/validation.md#body-models; quaternion identities."""

import numpy as np
import pytest

from pyrmb.bodies import quaternion as quat
from pyrmb.errors import UserError
from pyrmb.bodies.shapes import CUBE_SIDE, load_shape, read_vertex_file


def test_sphere42_geometry_and_radii():
    s = load_shape("sphere42")
    assert s.n_blobs == 42
    assert np.allclose(np.linalg.norm(s.r_ref, axis=1), 0.8912656)
    assert s.a == pytest.approx(0.2435531, abs=1e-7)
    # docs/validation.md#body-models: R_h = 1.0000
    assert s.translational_radius == pytest.approx(1.0000, abs=2e-4)
    # docs/validation.md#body-models: 0.982
    assert s.rotational_radius == pytest.approx(0.982, abs=2e-3)


def test_cube125_radius_and_isotropy():
    s = load_shape("cube125")
    assert s.n_blobs == 125
    # docs/validation.md#body-models
    assert s.translational_radius / CUBE_SIDE == pytest.approx(0.6655, rel=1e-2)
    N = s.body_mobility
    assert np.allclose(N[:3, :3], N[0, 0] * np.eye(3), rtol=1e-10, atol=1e-14)  # isotropic
    assert np.abs(N[:3, 3:]).max() < 1e-12 * N[0, 0]  # no coupling


def test_cube125h5_radius():
    assert load_shape("cube125h5").translational_radius == pytest.approx(1.001, abs=1e-3)


def test_body_factors_are_inverse_of_self_mobility():
    s = load_shape("cube125")
    from pyrmb.mobility.rpy import rpy_matrix

    M = rpy_matrix(s.r_ref, s.a)
    assert np.allclose(s.factors["Minv"] @ M, np.eye(len(M)), atol=1e-8)


def test_vertex_file_roundtrip(tmp_path):
    s = load_shape("sphere42")
    path = tmp_path / "ball.vertex"
    path.write_text(f"{s.n_blobs}\n" + "\n".join(" ".join(map(repr, r)) for r in s.r_ref + 5.0))
    v = read_vertex_file(str(path))
    assert np.allclose(v.r_ref, s.r_ref) and v.a == pytest.approx(s.a)
    assert v.translational_radius == pytest.approx(s.translational_radius, rel=1e-12)


@pytest.mark.parametrize(
    "text,match",
    [
        ("3\n0 0 0\n1 0 0\n", "header says 3 blobs"),
        ("x\n", "malformed"),
        ("2\n0 0\n1 1 1\n", "malformed"),
        # blobs on one line: K has rank 5 (or 3), so N = (K^T M^-1 K)^-1 does not exist
        ("1 0.5\n0 0 0\n", "lie on one line"),
        ("2\n0 0 0\n1 0 0\n", "lie on one line"),
        ("3\n0 0 0\n1 1 1\n2 2 2\n", "lie on one line"),
    ],
)
def test_vertex_file_malformed(tmp_path, text, match):
    path = tmp_path / "bad.vertex"
    path.write_text(text)
    with pytest.raises(UserError, match=f"bad.vertex.*{match}"):
        read_vertex_file(str(path))


def test_unknown_and_missing_shapes():
    with pytest.raises(UserError, match="unknown shape 'sphere43'"):
        load_shape("sphere43")
    with pytest.raises(UserError, match="does not exist"):
        load_shape("nowhere/ball.vertex")


def test_quaternion_rotation_identities():
    rng = np.random.default_rng(3)
    p, q = quat.random_unit(rng, 20), quat.random_unit(rng, 20)
    Rp, Rq = quat.rotation_matrix(p), quat.rotation_matrix(q)
    assert np.allclose(np.einsum("nij,nkj->nik", Rp, Rp), np.eye(3))  # orthogonal
    assert np.allclose(np.linalg.det(Rp), 1.0)
    assert np.allclose(quat.rotation_matrix(quat.product(p, q)), Rp @ Rq)  # homomorphism
    axis, angle = np.array([0.0, 0.0, 1.0]), 0.3
    R = quat.rotation_matrix(quat.from_axis_angle(axis, angle))
    assert np.allclose(R, [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    assert np.allclose(np.linalg.norm(quat.normalise(3 * p), axis=1), 1.0)
