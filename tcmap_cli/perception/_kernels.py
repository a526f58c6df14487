"""Compiled per-frame loops of the meshing (see :mod:`tcmap_cli._jit`).

Each replaces a vectorised numpy version that built (samples × window) temporaries or a Python
loop over KD-tree neighbour lists; the results are the same values, element for element.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tcmap_cli._jit import lazy_kernel

__all__ = [
    "grid_faces_kernel",
    "median_depth_kernel",
    "nearest_mesh_depth_kernel",
    "nearest_other_kernel",
    "table_match_kernel",
]


def _median_depth(
    depth: NDArray[np.float32], valid: NDArray[np.bool_], rr: NDArray[np.int64],
    cc: NDArray[np.int64], h: int,
) -> NDArray[np.float64]:  # fmt: skip
    """Median of the valid depth in the (2h+1)² window around each sample.

    Window pixels past the image edge are clamped to it (so an edge pixel counts again, as a
    clipped index gather does). The median of an even count is the mean of the two middle
    values, in float64. Every sample pixel itself is valid, so the count is ≥ 1.
    """
    n = rr.shape[0]
    rows, cols = depth.shape
    side = 2 * h + 1
    buf = np.empty(side * side, dtype=np.float32)
    out = np.empty(n, dtype=np.float64)
    for i in range(n):
        k = 0
        for dr in range(-h, h + 1):
            r = min(max(rr[i] + dr, 0), rows - 1)
            for dc in range(-h, h + 1):
                c = min(max(cc[i] + dc, 0), cols - 1)
                if valid[r, c]:
                    # insertion sort as the values arrive
                    v = depth[r, c]
                    j = k
                    while j > 0 and buf[j - 1] > v:
                        buf[j] = buf[j - 1]
                        j -= 1
                    buf[j] = v
                    k += 1
        lo = np.float64(buf[(k - 1) // 2])
        hi = np.float64(buf[k // 2])
        out[i] = 0.5 * (lo + hi)
    return out


def _nearest_mesh_depth(
    px: NDArray[np.float64], py: NDArray[np.float64], z: NDArray[np.float64],
    bnd: NDArray[np.int64], cols: NDArray[np.int64], rows: NDArray[np.int64], reach: float,
) -> NDArray[np.float64]:  # fmt: skip
    """Smallest ``z`` of the points (px, py) within ``reach`` of each pixel (cols, rows).

    A query with no point within reach keeps its own vertex's depth ``z[bnd]``.
    """
    n = bnd.shape[0]
    r2 = reach * reach
    out = np.empty(n, dtype=np.float64)
    for i in range(n):
        qx = np.float64(cols[i])
        qy = np.float64(rows[i])
        best = np.inf
        found = False
        for j in range(px.shape[0]):
            dx = px[j] - qx
            dy = py[j] - qy
            if dx * dx + dy * dy <= r2:
                found = True
                if z[j] < best:
                    best = z[j]
        out[i] = best if found else z[bnd[i]]
    return out


def _grid_faces(
    ids: NDArray[np.int64], verts: NDArray[np.float64], diagonal_px: float, focal_px: float,
    max_rise_per_spacing: float,
) -> NDArray[np.int64]:  # fmt: skip
    """Triangles of the grid cells, without the ones spanning a depth discontinuity.

    ``ids`` (R, C) int64: vertex index of each grid sample, -1 where none. A cell with four
    corners a (top-left), b (top-right), c (bottom-left), d (bottom-right) gives two triangles
    split along its shorter 3-D diagonal, one with three corners gives that one. The faces come
    in four groups — (a, c, b), (b, c, d), (a, c, d), (a, d, b) — each in raster order of the
    cells. A face is dropped when its depth range exceeds ``max_rise_per_spacing`` × its
    in-plane spacing, ``diagonal_px`` × its mean depth / ``focal_px`` (metres).
    """
    rows, cols = ids.shape
    n_cells = max(rows - 1, 0) * max(cols - 1, 0)
    out = np.empty((2 * n_cells, 3), dtype=np.int64)
    n = 0
    for g in range(4):
        for i in range(rows - 1):
            for j in range(cols - 1):
                a, b = ids[i, j], ids[i, j + 1]
                c, d = ids[i + 1, j], ids[i + 1, j + 1]
                va, vb, vc, vd = a >= 0, b >= 0, c >= 0, d >= 0
                full = va and vb and vc and vd
                ad_short = False
                if full:
                    l_ad = 0.0
                    l_bc = 0.0
                    for x in range(3):
                        t = verts[a, x] - verts[d, x]
                        l_ad += t * t
                        t = verts[b, x] - verts[c, x]
                        l_bc += t * t
                    ad_short = l_ad < l_bc
                if g == 0:
                    take = (full and not ad_short) or (va and vb and vc and not vd)
                    p, q, r = a, c, b
                elif g == 1:
                    take = (full and not ad_short) or (vb and vc and vd and not va)
                    p, q, r = b, c, d
                elif g == 2:
                    take = (full and ad_short) or (va and vc and vd and not vb)
                    p, q, r = a, c, d
                else:
                    take = (full and ad_short) or (va and vd and vb and not vc)
                    p, q, r = a, d, b
                if not take:
                    continue
                zp, zq, zr = verts[p, 2], verts[q, 2], verts[r, 2]
                zmean = (zp + zq + zr) / 3.0
                rise = max(zp, zq, zr) - min(zp, zq, zr)
                if rise > max_rise_per_spacing * (diagonal_px * zmean / focal_px):
                    continue
                out[n, 0], out[n, 1], out[n, 2] = p, q, r
                n += 1
    return out[:n]


def _table_match(
    rgb: NDArray[np.uint8], table: NDArray[np.uint8], done: NDArray[np.bool_],
    out: NDArray[np.uint8], missing: NDArray[np.bool_],
) -> int:  # fmt: skip
    """Look each pixel's colour up in a block-major table of 16³-colour blocks.

    ``rgb`` (H, W, 3) uint8 (any strides); ``table`` (2²⁴,) uint8, 1 = match, at index
    block · 4096 + offset with block = (r>>4, g>>4, b>>4) and offset = (r&15, g&15, b&15), each
    as a base-16 number; ``done`` (4096,) bool, the blocks filled in. Writes ``out`` (H, W)
    0/1 and, for a pixel whose block is not filled in yet, sets ``missing[block]`` instead.
    Returns the number of such pixels (0: ``out`` is complete).
    """
    rows, cols = out.shape
    n_missing = 0
    for i in range(rows):
        for j in range(cols):
            r = np.int64(rgb[i, j, 0])
            g = np.int64(rgb[i, j, 1])
            b = np.int64(rgb[i, j, 2])
            block = ((r >> 4) << 8) | ((g >> 4) << 4) | (b >> 4)
            if done[block]:
                out[i, j] = table[(block << 12) | ((r & 15) << 8) | ((g & 15) << 4) | (b & 15)]
            else:
                missing[block] = True
                out[i, j] = 0
                n_missing += 1
    return n_missing


def _nearest_other(
    depth: NDArray[np.float32], mask: NDArray[np.bool_], rows: NDArray[np.int64],
    cols: NDArray[np.int64], off: NDArray[np.int64],
) -> NDArray[np.float32]:  # fmt: skip
    """Smallest valid depth outside ``mask`` at the offsets ``off`` × ``off`` around each pixel.

    Offsets past the image edge are clamped to it; inf where no such pixel has depth.
    """
    n = rows.shape[0]
    h, w = depth.shape
    out = np.empty(n, dtype=np.float32)
    for i in range(n):
        best = np.float32(np.inf)
        for dr in off:
            r = min(max(rows[i] + dr, 0), h - 1)
            for dc in off:
                c = min(max(cols[i] + dc, 0), w - 1)
                d = depth[r, c]
                if not mask[r, c] and np.isfinite(d) and d < best:
                    best = d
        out[i] = best
    return out


#: Loaders of the compiled kernels.
median_depth_kernel = lazy_kernel(_median_depth)
nearest_mesh_depth_kernel = lazy_kernel(_nearest_mesh_depth)
grid_faces_kernel = lazy_kernel(_grid_faces)
table_match_kernel = lazy_kernel(_table_match)
nearest_other_kernel = lazy_kernel(_nearest_other)
