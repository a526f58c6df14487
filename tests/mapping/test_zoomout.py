"""Plain ZoomOut: exact recovery on an isometric copy, and agreement with pyFM's."""

import numpy as np
import pytest
import scipy.sparse as sp

from tcmap_cli.bench.synthetic import bent_copy
from tcmap_cli.errors import MappingError
from tcmap_cli.mapping import zoomout
from tcmap_cli.mapping.surface import mesh_neighbours
from tcmap_cli.mapping.zoomout import fmap_from_pointwise, refine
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


def test_local_search_refines_like_brute_force(bent_pair):
    # The first step searches all dst rows, the later ones the 16 nearest (in 3-D) of the step
    # before's match: from a start map with 20 % random matches, the same map as brute force.
    # (Started from that map instead, 8 % of the rows stayed where it had put them.)
    _, dst, gt, b_src, b_dst = bent_pair
    rng = np.random.default_rng(2)
    pi0 = gt.copy()
    wrong = rng.random(len(pi0)) < 0.2
    pi0[wrong] = rng.integers(0, dst.n_vertices, wrong.sum())
    c0 = fmap_from_pointwise(b_src.evecs[:, :6], b_src.mass, b_dst.evecs[:, :6], pi0)
    args = (b_src.evecs, b_src.mass, b_dst.evecs, c0, 36)
    brute = refine(*args)
    for k in (dst.n_vertices, 16):  # a table of every row: each step is a brute-force search
        local = refine(*args, neighbours=mesh_neighbours(dst, k))
        assert np.mean(local.pi_src_to_dst == brute.pi_src_to_dst) >= 0.998, k
        np.testing.assert_allclose(local.fmap, brute.fmap, atol=1e-3)
    with pytest.raises(MappingError, match="neighbour table"):
        refine(*args, neighbours=mesh_neighbours(dst, 16)[:10])


def test_local_final_step_of_a_subsampled_refinement(bent_pair):
    # Steps on 200-row subsets (brute force), then the final step over all rows searched near
    # each row's last match (sampled rows) or near the prior (the others).
    _, dst, gt, b_src, b_dst = bent_pair
    c0 = fmap_from_pointwise(b_src.evecs[:, :6], b_src.mass, b_dst.evecs[:, :6], gt)
    rng = np.random.default_rng(3)
    sample = {
        "src_sample": np.sort(rng.choice(len(gt), 200, replace=False)),
        "dst_sample": np.sort(rng.choice(dst.n_vertices, 200, replace=False)),
    }
    args = (b_src.evecs, b_src.mass, b_dst.evecs, c0, 30)
    brute = refine(*args, **sample)
    local = refine(*args, **sample, prior=gt, neighbours=mesh_neighbours(dst, 16))
    np.testing.assert_array_equal(local.fmap, brute.fmap)  # the subsampled steps: brute force
    assert np.mean(local.pi_src_to_dst == brute.pi_src_to_dst) >= 0.998
    rows = np.arange(0, len(gt), 5)
    brute_rows = refine(*args, **sample, final_rows=rows)
    local_rows = refine(
        *args, **sample, final_rows=rows, prior=gt, neighbours=mesh_neighbours(dst, 16)
    )
    assert np.mean(local_rows.pi_src_to_dst == brute_rows.pi_src_to_dst) >= 0.99
