"""Plain ZoomOut: exact recovery on an isometric copy, and agreement with pyFM's."""

import numpy as np
import pytest
import scipy.sparse as sp

from tcmap_cli.bench.synthetic import bent_copy
from tcmap_cli.errors import MappingError
from tcmap_cli.mapping import zoomout
from tcmap_cli.mapping.zoomout import fmap_from_pointwise
from tcmap_cli.spectral import laplacian_basis


@pytest.fixture(scope="module")
def bent_pair():
    """A jittered sheet and an isometrically bent copy of it with permuted vertices."""
    src, dst, gt_src_to_dst = bent_copy(500, seed=7)
    return src, dst, gt_src_to_dst, laplacian_basis(src, 40), laplacian_basis(dst, 40)


def _accuracy(pi, gt, dst):
    err = np.linalg.norm(dst.vertices[pi] - dst.vertices[gt], axis=1) / np.sqrt(dst.area)
    return float(np.mean(pi == gt)), float(err.mean())


def test_recovers_identity_on_isometric_copy(bent_pair):
    _, dst, gt, b_src, b_dst = bent_pair
    # Start from the coarse (4 × 4) functional map of the true correspondence: it fixes the
    # sign and symmetry ambiguity that no intrinsic method can, and nothing finer.
    c0 = fmap_from_pointwise(b_src.evecs[:, :4], b_src.mass, b_dst.evecs[:, :4], gt)
    res = zoomout(b_src, b_dst, i_start=4, i_max=40, fmap0=c0)
    exact, mean_err = _accuracy(res.pi_src_to_dst, gt, dst)
    assert exact >= 0.95, exact
    assert mean_err <= 0.01, mean_err
    assert res.fmap.shape == (40, 40)
    assert res.n_queries == 37
    np.testing.assert_array_equal(res.j_per_i, np.arange(5, 41))


def test_agrees_with_pyfm(bent_pair):
    pyfm_zoomout = pytest.importorskip("pyFM.refine.zoomout")
    _, dst, gt, b_src, b_dst = bent_pair
    rng = np.random.default_rng(1)
    # A noisy initial map: the true one with 20 % of the points sent to random vertices.
    pi0 = gt.copy()
    wrong = rng.random(len(pi0)) < 0.2
    pi0[wrong] = rng.integers(0, dst.n_vertices, wrong.sum())
    c0 = fmap_from_pointwise(b_src.evecs[:, :6], b_src.mass, b_dst.evecs[:, :6], pi0)

    ours = zoomout(b_src, b_dst, i_start=6, i_max=36, fmap0=c0)
    # pyFM's FM_12 (k2, k1) maps mesh 1 → mesh 2; with mesh 1 = dst and mesh 2 = src it is our C.
    fm, p2p_21 = pyfm_zoomout.zoomout_refine(
        c0, b_dst.evecs, b_src.evecs, nit=30, step=1, A2=sp.diags(b_src.mass), return_p2p=True
    )
    np.testing.assert_allclose(ours.fmap, fm, atol=1e-6)
    agree = np.mean(ours.pi_src_to_dst == p2p_21)
    assert agree >= 0.99, agree
    ours_exact, ours_err = _accuracy(ours.pi_src_to_dst, gt, dst)
    pyfm_exact, pyfm_err = _accuracy(np.asarray(p2p_21), gt, dst)
    assert ours_exact >= pyfm_exact - 0.005
    assert ours_err <= pyfm_err + 1e-3


def test_needs_enough_eigenvectors(bent_pair):
    _, _, _, b_src, b_dst = bent_pair
    with pytest.raises(MappingError, match="need ≥ 50 eigenvectors"):
        zoomout(b_src, b_dst, i_max=50)
