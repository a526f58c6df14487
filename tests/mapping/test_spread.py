"""The extrinsic term's alignment keeps the extent of the tracked points' images on the target."""

from __future__ import annotations

import numpy as np
import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.mapping import MapperOptions, TargetModel
from tcmap_cli.mapping.extrinsic import extrinsic_columns, keep_spread
from tcmap_cli.mapping.rigid import RigidFit
from tcmap_cli.mesh import Mesh
from tcmap_cli.sim.shapes import beam


def _beam_and_arc() -> tuple[np.ndarray, TargetModel]:
    """A straight 30 × 5 × 2 cm beam's vertices and the same beam bent into a 60° arc."""
    b = beam(0.30, 0.05, 0.02, 0.01)
    v = b.vertices
    radius = 0.30 / np.deg2rad(60.0)
    ang = v[:, 0] / radius
    arc = v.copy()
    arc[:, 0] = (radius + v[:, 2]) * np.sin(ang)
    arc[:, 2] = (radius + v[:, 2]) * np.cos(ang) - radius
    return v, TargetModel(Mesh(arc, b.faces), None)  # type: ignore[arg-type]  # vertices only


def _aligned(x, target, opts, pi_prev, first_pi) -> np.ndarray:
    """The extrinsic term's aligned positions (M, 3) of ``x`` (weight 1, no normals)."""
    src, _ = extrinsic_columns(x, target, opts, 1.0, pi_prev, None, first_pi)
    assert src is not None
    return src


def _axis_extent(points: np.ndarray) -> float:
    """Std of ``points`` along the target's long axis (x)."""
    return float(points[:, 0].std())


def _compressed(target: TargetModel, factor: float) -> np.ndarray:
    """Each vertex's match moved to the target vertex nearest to it pulled towards the middle."""
    y = target.vertices
    pulled = y * [factor, 1.0, 1.0]
    d = np.linalg.norm(pulled[:, None, :] - y[None, :, :], axis=2)
    return np.argmin(d, axis=1).astype(np.int64)


@pytest.mark.parametrize("tol", [0.0, 0.1])
def test_a_compressed_map_does_not_become_the_alignment(tol):
    """A straight beam whose previous map shrank its arc to 60 % along the axis (first map right).

    The affine fit alone takes the shrunk matches as the shape (the aligned points span 60 %
    of the arc's extent, so the map keeps shrinking); with the extent kept it spans ≥ 90 %.
    """
    x, target = _beam_and_arc()
    truth = np.arange(len(x), dtype=np.int64)
    opts = MapperOptions(extrinsic_spread_tol=tol)
    aligned = _aligned(x, target, opts, _compressed(target, 0.6), truth)
    ratio = _axis_extent(aligned) / _axis_extent(target.vertices)
    if tol == 0:
        assert ratio < 0.7
    else:
        assert 0.88 < ratio < 0.92  # brought back to the band's edge, 1 − tol


def test_a_real_stretch_is_still_absorbed():
    """The beam 18 % shorter than its target, matched right: the alignment is the affine fit."""
    x, target = _beam_and_arc()
    truth = np.arange(len(x), dtype=np.int64)
    short = x * [1 / 1.18, 1.0, 1.0]
    got = [
        _aligned(short, target, MapperOptions(extrinsic_spread_tol=tol), truth, truth)
        for tol in (0.0, 0.1)
    ]
    np.testing.assert_allclose(got[1], got[0], atol=1e-12)
    ratio = _axis_extent(got[1]) / _axis_extent(target.vertices)
    assert ratio > 0.95


def test_flat_images_are_left_alone():
    """A flat set of images (zero spread across) is not scaled across its plane."""
    u, v = np.meshgrid(np.linspace(-0.1, 0.1, 21), np.linspace(-0.05, 0.05, 11))
    first = np.column_stack([u.ravel(), v.ravel(), np.zeros(u.size)])  # principal axes x, y
    ref = first * [0.5, 1.0, 1.0]
    fit = RigidFit(np.eye(3), np.zeros(3))
    noise = np.random.default_rng(0).normal(0.0, 1e-3, (len(ref), 1))
    x = ref + [0.0, 0.0, 1.0] * noise  # off the plane
    kept = keep_spread(fit, ref, first, 0.1)
    out = kept.apply(x)
    np.testing.assert_allclose(out[:, 2], x[:, 2], atol=1e-12)
    assert out[:, 0].std() == pytest.approx(0.9 * first[:, 0].std(), rel=1e-6)
    assert out[:, 1].std() == pytest.approx(x[:, 1].std(), rel=1e-6)


@pytest.mark.parametrize("tol", [-0.1, 1.0, float("nan")])
def test_bad_spread_tolerance_is_refused(tol):
    with pytest.raises(InputError, match="extrinsic_spread_tol"):
        MapperOptions(extrinsic_spread_tol=tol)
