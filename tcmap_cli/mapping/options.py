"""Options of the time-consistent mapper (defaults: the paper's, and docs/mapper.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from tcmap_cli.errors import InputError

__all__ = ["PRESETS", "MapperOptions"]

#: Named option sets (``--preset``): the default, the paper as printed, and a faster variant.
PRESETS = ("default", "paper", "fast")


@dataclass(frozen=True)
class MapperOptions:
    """How frames are mapped.

    Attributes
    ----------
    i_initial : basis size at which the first frame's map starts (paper: 4).
    i_update : basis size at which later frames' map refinement (17)–(18) starts (paper: 5);
        None = i_max − 7 (at least i_initial; see :attr:`map_start`). The pointwise warm
        start already carries the previous map's low modes: measured on the synthetic sheets
        (also at 3–5× their speed) and the rendered recordings, starting at 20 of 30 changes
        neither map error nor drift and saves 15 of the 26 pointwise steps; at 23 the bench
        sheets' map error, drift and jumps are unchanged and the stress scenarios within
        0.002 (docs/speed.md), three steps fewer again (≈ 0.7 ms of a 14 ms step at 500
        nodes); at 25 the hat's map error rose 0.030 → 0.036 on one seed.
    i_max : final basis size (paper: 30).
    j_max : eigenvectors computed on the target; None = 2·i_max (room for the slanted J).
    step : increment of I per ZoomOut iteration (paper: 1).
    slant : use the slanted J of eq. (20); False gives the classic J = I.
    align : how the new basis is aligned to the previous one: "sign" = diagonal signs of C^M
        (eq. 13, the paper), "procrustes" = nearest orthogonal matrix to C^M (handles order swaps
        of near-equal eigenvalues).
    warm : map warm start: "block" = top-left block of C(k−1) (eq. 16, the paper), "pointwise" =
        C recomputed on the new basis from the previous point map pi(k−1).
    tracking : "vertex" = tracked points snap to retrieved vertices (eq. 15, the paper);
        "smooth" = they move by the spectrally matched displacement, low-pass filtered in the
        tracked basis, and are projected onto the retrieved surface (sub-vertex).
    smooth_modes : eigenvectors used to low-pass the displacement in "smooth" tracking.
    boundary_weight : weight, in that low-pass fit, of tracked points matched to a boundary
        vertex of the retrieved mesh (1 = like the others; measured on the rendered sample,
        where the sheet's ends leave the view, 0 lowers the drift from 0.066 to 0.060 √area).
    hidden_edge : a tracked point whose smoothly moved position lies beyond the retrieved
        boundary by more than this many median edge lengths (in the plane of the closest face)
        is hidden (its material is not visible): it keeps the moved position instead of being
        snapped onto the edge. 0 = never.
    hidden_far : the same for a moved position this many edges from the surface in any
        direction. 0 = never.
    occlusion_weight : weight, in the displacement fit, of tracked points matched to a vertex on
        an occlusion edge of the retrieved mesh (``Mesh.occlusion_boundary``: the object goes on
        behind an occluder or out of the view there, so the match only says "at the edge").
    occlusion_hide : a tracked point matched to an occlusion-edge vertex, or carried beyond an
        occlusion edge by more than this many median edge lengths, is hidden (its material
        went behind the occluder) instead of being placed on the edge. < 0 = never (only the
        general ``hidden_edge`` test applies).
    strain_weight : β of the occlusion-aware displacement fit, used in frames whose retrieved
        mesh has an occlusion edge (0 = the plain low-pass fit in every frame). There a match
        only says where the surface is (its normal component) except at the object's own
        edges, which also pin the motion across the edge; the tangential motion is carried
        from them by a linearised edge-length (strain) penalty of weight β on the tracked
        points' first-frame edges (see :func:`tcmap_cli.mapping.track.aperture_fit`).
    isometric_tol : when the target's area is within this fraction of the first frame's
        retrieved area, the deformation is taken as isometric (bending, no stretch) and the
        strain fit runs in every frame, not only in frames with an occlusion edge (a sheet's
        steep sides turn away from the camera at its own silhouette and slide like occluded
        material). Measured ratios: isometric sheets 1.07–1.11 (the first view misses steep
        parts), a beam stretched 17.5 % 1.22, a closed beam seen from one side 3.0. At 0.15,
        with ``isometric_tangential`` and ``isometric_closest`` (stress scenarios, seeds 0–2):
        the U's map error 0.047/0.039/0.052 → 0.037/0.034/0.034, tracking median 0.032–0.036
        → 0.019–0.022, p90 0.22–0.25 → 0.058–0.065, jumps 0.6–1.6 → 0.04–0.14 %; square
        0.029–0.030 → 0.024–0.026; hat within 0.002; beam and occluded sheet unchanged (not
        taken as isometric). 0 = only in frames with an occlusion edge (the control loop: at
        0.15 the sample's closed loop fell from −91 % to −71 %,
        ``control.mapper.loop_mapper_options``).
    isometric_tangential : τ of the strain fit in the frames where it runs only because the
        sequence is taken as isometric (no occlusion edge in view). With τ = 0 a slide of the
        surface along itself that keeps every edge length (a U turning about its own axis)
        costs nothing and is seen by the object's own edges alone: on the U, seed 1, the
        tracked points slid 7 cm along it from frame 25, when the steep sides' shaded pixels
        left the mask (map error 0.077, 70 % of the points hidden by the end). 0.01–0.1 all
        anchor it (U map 0.038–0.047 before ``isometric_closest``); 0.3 lets the silhouette's
        pull back in (0.041–0.050, p90 0.14–0.17). With ``isometric_closest`` the U meets
        the goal at 0.03 on seeds 0–5, at 0.01 on two of seeds 0–2, at 0.1 on none (p90
        up to 0.11).
    isometric_closest : in those frames, the normal part of an interior point's data is where
        the retrieved surface is under X(k−1) (its closest point there, with that point's
        normal), not its spectral match's normal part: where the mesh loses material at once
        the matches jump along the surface (the U, seed 2, frame 25: the visible points moved
        9 mm against their material's 4.6 mm, the hidden ones 16–23 mm against 3.9 mm), and on
        a curved surface a match slid along it has a wrong normal part too. The U, seeds 0–2:
        map error 0.038/0.040/0.043 → 0.037/0.034/0.034, tracking p90 0.096/0.092/0.119 →
        0.065/0.058/0.061 (the goal on every seed); square and hat within 0.002. In frames
        with an occlusion edge it was worse (occluded sheet jumps 0.09–0.12 → 0.23–0.58 %)
        and is not used there.
    strain_tangential : τ, the weight (relative to the normal part) of the tangential part
        of an interior match, and of the along-edge part of an own-edge match, in that fit.
    hidden_keep_map : a hidden point keeps its previous target vertex instead of the one its
        extrapolated basis row maps to (its material is not observed). Off: on the occluded
        sheet it cut the jumps 0.65–0.79 → 0.13–0.24 % but raised the map error 0.033 →
        0.040–0.045, and the sample's closed loop did worse (docs/mapper.md).
    hidden_max_move : a hidden point's target image moves at most this far per frame, in
        √(target area) (0 = no limit): its material is not observed, and a far move of the
        map of its extrapolated basis row is not evidence. Half the jump threshold: on the
        occluded stress sheet the jumps went 0.65/0.62/0.79 → 0.14/0.11/0.23 % (seeds 0–2),
        map error 0.033/0.033/0.034 → 0.035/0.034/0.035; the U's 2.6/1.5/1.7 → 1.9/0.8/1.2 %,
        map 0.047/0.039/0.053 → 0.056/0.041/0.049 (docs/mapper.md). The control loop keeps
        it off (``control.mapper.loop_mapper_options``).
    hidden_max_speed : a hidden point moves at most this many times the 95th percentile of
        the visible points' motion in a frame (0 = no limit). Its motion is extrapolated by the
        displacement fit, which can jump where the retrieved mesh's edges change: on the
        occluded stress sheet (seed 2, frame 27) the arching sheet rose to within the occluder
        margin of the plate, its occlusion edge lost 19 of 32 vertices and the hidden points
        moved 5 cm while their material moved 5 mm. Seeds 0/1/2, tracking p90 and map error:
        occluded 0.070/0.073/0.084 → 0.056/0.073/0.079, 0.035/0.034/0.035 →
        0.034/0.034/0.035; U 0.055/0.042/0.050 → 0.047/0.039/0.052; beam, square and hat
        within 0.002. At 2: occluded p90 0.063/0.070/0.082; at 1 seed 0 worse (0.092).
    max_speedup : a frame's displacement fit is rejected when the points it was fitted on
        move, in the median, more than this many times as far as the fit moved them in the
        last three frames (the median of those, rejected fits included) plus half a median
        edge; the points then move as they did in the previous frame (0 = never). On the
        occluded stress sheet perceived on the fly (seed 0, frame 27) the arching sheet rose to
        within the occluder margin of the plate, two thirds of the occlusion edge became the
        sheet's own edge for the fit, and the visible points moved 25 mm while their material
        moved 4 mm; the tracking never recovered (p90 0.126 → 0.070 with the check).
        Measured in docs/mapper.md.
    hidden_map_weight : weight of hidden points (relative to their area) in the functional
        maps towards the target; their basis rows are extrapolated.
    track_hidden_weight : weight of a tracked point flagged hidden in the frame before
        (relative to its area) in the tracking's functional map C = Φᵀ A Φ[Π] (11)–(12): its
        material is not on the retrieved surface, so with its full area the match is one
        between a surface with that material and one without (the displacement fit already
        ignores it). 1 = full area. 0 together with ``track_extrinsic_weight`` 6 and
        ``track_noise_ref`` (measured on the fly, seeds 0–2, docs/mapper.md "Held-out
        scenarios"): held-out mean map error 0.044 → 0.037, every stress scenario within
        +0.001 (the occluded sheet over seeds 0–4 0.0366 → 0.0370, jumps 0.35 → 0.30 %).
        Alone it cost the U's seed 1 (0.035 → 0.041) and the occluded sheet's jumps; with the
        stronger 3-D term it does neither.
    map_hold : ε of the hysteresis in the final pointwise step towards the target: a point
        keeps its previous target vertex unless the new one is nearer in that step's
        embedding (spectral rows times C, with the extrinsic columns) by more than a factor
        1 + ε. 0 = off. Only on open targets and in sequences that do not stretch
        (``map_hold_tol``): where the images must keep moving. With the tracking above
        (on the fly): the occluded stress sheet's jumps 0.19 / 0.15 / 0.43 / 0.15 / 0.57 % →
        0.11 / 0.08 / 0.19 / 0.06 / 0.13 % (seeds 0–4, the goal's 0.3 % met on every seed),
        its map 0.0370 → 0.0364 (mean); the held-out fold, moving bar and U better, the tilted
        hat 0.037 → 0.038. On a closed target (a beam 0.8 m away, matched ratio 1.12–1.14)
        it cost 0.037 / 0.035 / 0.037 → 0.044 / 0.037 / 0.042 with jumps 0.15 → 0.30–0.35 %:
        off there. Alone (with the tracking's 3-D term at 3) it was no gain on the held-out
        scenes (docs/mapper.md, "Held-out scenarios").
    map_hold_tol : the hysteresis runs only when the area of the target faces matched by the
        first frame's map (two or more vertices matched) is within this fraction of the first
        retrieved area (a first view that misses material reads as stretch against the whole
        target's area, not against the matched part's). Measured ratios: the stretched beam
        1.48–1.56, every other stress and held-out scene 0.91–1.14.
    extrinsic_weight : w of the extrinsic term appended to the pointwise step towards the
        target (0 = off for every kind of target, the paper).
    extrinsic_weight_isometric : the map's extrinsic weight instead of ``extrinsic_weight``
        when the deformation is taken as isometric (``isometric_tol``) and the target is not
        turn-ambiguous (``symmetric_tol``): under bending without stretch the spectral map is
        right by itself, and the 3-D term only adds the bias of its alignment. None =
        ``extrinsic_weight`` (the pipeline's: 1.5 cost the U 0.37–0.46 % of jumps against
        0.05–0.11 %; the control loop sets it, ``control/mapper.py``).
    extrinsic_weight_symmetric : the same when the target is turn-ambiguous, whatever the
        deformation: a surface of revolution or a square, about whose symmetry the spectral map
        can turn; the 3-D term is what holds the turn. None = ``extrinsic_weight``. 6 instead
        of 3 (on the fly, seeds 0–2): the held-out tilted hat's map 0.039 / 0.040 / 0.040 →
        0.036 / 0.037 / 0.038, jumps 0.12–0.20 → 0.06–0.15 %; the stress hat 0.023 / 0.024 /
        0.023 → 0.023 / 0.024 / 0.022; no other stress or held-out target is turn-ambiguous
        (their maps identical), not even the twisted square (λ₂/λ₁ − 1 = 0.13).
    symmetric_tol : the target is turn-ambiguous when its first two nonzero Laplacian
        eigenvalues are within this fraction of each other (λ₂ ≤ (1 + tol) λ₁: a symmetry maps
        one eigenfunction onto the other). Measured λ₂/λ₁ − 1: the simulator's hats 0.012–0.015,
        a hat at rest as the camera sees it (640×480, noise) 0.067, a twisted square 0.125, a
        tilted hat seen from low and to the side 0.29, every sheet, U and strip 0.9–1.3, beams
        3.0. 0.1 takes the captured hat and leaves every other target measured as it is.
    extrinsic_fit : how the tracked points are aligned to their previous matches Y[π(k−1)] for
        the extrinsic term: "rigid" (Kabsch) or "affine" (also absorbs uniform stretch, so a
        non-isometric target does not bias the term).
    extrinsic_spread_tol : after the fit of ``extrinsic_fit``, the aligned points are scaled
        along the principal axes of Y[π(k−1)] so that the spread of those matches stays within
        a factor 1 ± this of the spread of the first frame's matches Y[π(1)] along the same
        axis (0 = off). The tracked points are one material: their images' extent on the
        target does not change, however the object bends or stretches, but the affine fit took
        a compressed map as the shape and reinforced it frame after frame (a beam bent into an
        arc, 0.8 m away: the images' long axis shrank 7.6 → 4.9 cm, map 0.035 → 0.14 √area by
        frame 9). 0.1: that beam 0.079 / 0.074 / 0.082 → 0.037 / 0.036 / 0.038 (seeds 0–2),
        every other stress, held-out and closed-object scene within ±0.0005 of its mean; 0.05
        and 0.2 measured too (docs/mapper.md, "Keeping the extent of the images").
    first_extrinsic_weight : the same for the first frame (on the ICP-aligned points), where
        the shape is usually still far from the target: measured, 3 worsens the first map of a
        bending sheet 5×, while 1 keeps it and stops a thin stretched beam's first map from
        flipping end to end (0.23 → 0.03 √area).
    first_refits : after the first frame's map, fit the extrinsic alignment to that map
        (``extrinsic_fit``) and refine again, this many times, on a closed target (a partial
        view of a beam: its twisted, stretched stress beam 0.051/0.039/0.044 without against
        0.034/0.033/0.036, seeds 0–2).
    first_refits_open : the same on an open target (sheet, hat, cloth). 0: on random held-out
        hats the affine re-fit moved a good first map away (sequence map error 0.059 → 0.042,
        0.063 → 0.045), as on stretched hats and sheets (0.085 → 0.062, 0.076 → 0.068); the
        stress and held-out benches' open scenes move by ±0.003 at most.
    normal_weight : on a closed target, the extrinsic term of the map towards the target also
        compares unit normals (the view's, turned by the alignment's rotation, against the
        target's outward ones), at this many √(target area) of distance per unit of normal
        difference: a point matched to the opposite face (normals differ by 2) costs as if it
        were 2 × this farther away. The faces of a beam are intrinsically alike and its top and
        bottom 2–4 cm apart, so without it part of the visible top was matched to the bottom
        (far beam, first frame: 106 of 260 top points, map 0.088 → 0.035 √area). Measured on
        the fly, seeds 0–2, map error (0 / 0.1): twisted stretched beam 0.051 / 0.040 /
        0.045 → 0.038 / 0.033 / 0.038, far beam 0.076 / 0.076 / 0.081 → 0.079 / 0.074 /
        0.082; see docs/mapper.md. Open targets (sheets, hats) are not affected. 0 = off.
    track_extrinsic_weight : the same for the basis-tracking step (11) between frames, at
        most: it is lowered where the frame is noisy (``track_noise_ref``). 6 (with
        ``track_hidden_weight`` 0) instead of 3: the fold 0.053 → 0.037, the fast U 0.056 →
        0.042, the tilted hat 0.047 → 0.037 (map, mean of seeds 0–2); alone (at full area for
        hidden points) it cost the occluded stress sheet 0.005 and 1.16 % jumps on seed 2.
    track_noise_ref : ν_ref, the noise-to-size ratio above which the tracking's 3-D weight is
        lowered: × (ν_ref / ν)², ν = the retrieved surface's median umbrella offset along the
        normal / √area (:func:`~tcmap_cli.mapping.basis_tracking.surface_noise`), each frame.
        Measured ν: 0.0011–0.0014 on sheets and hats 0.45–0.6 m away, 0.0024 on a beam 0.8 m
        away, whose map lost 0.037 → 0.048 at weight 6 (its tracking median doubled: the term
        pulled the matches onto noisy positions) and is 0.036 with it. 0 = off.
    track_start : basis size at which the tracking refinement (11)–(12) starts (the paper:
        i_update); None = i_max // 2 + 1, 16 at I_max = 30 (at least i_initial; see
        :attr:`track_from`). It sets how far a frame may move from the last. Measured at
        I_max = 30 on an earlier mapper (before the tracking's 3-D term and strain fit): the
        drift of sequences at 3–5× the usual speed +2 % at 15 against 10, +11 % at 20. On the
        current one 16 against 10 leaves the bench's map error, drift and jumps as they were
        (500–5000 nodes, seeds 0–2; 500 and 2000 also at 3–4× the speed; the drift at 1000 nodes
        +0.0002), the stress scenarios within their spread and the held-out ones better
        (docs/mapper.md), three pointwise levels fewer (−4 to −8 % per step at 500 nodes).
    track_step : increment of I in the tracking refinement. Measured: 2 keeps the map error
        and drift of 1, also at 3–5× the usual speed, with half the pointwise steps.
    eig_warm_start : warm-start the eigen-solver from the previous frame's subspace.
    eig_tol : residual every eigenpair of a frame's basis must reach in the warm-started
        solver (``‖Wφ − λAφ‖_{A⁻¹} / λ_k``; eigenvalue errors are of the order of its square).
        Measured (bench sheets, seeds 0–2): 4e-2 instead of 1e-2 takes one shift-invert
        iteration instead of two (≈ 1.5 ms less at 500 nodes, ≈ 15 ms at 5000); map error
        unchanged at 500–5000 nodes, mean drift 0.0095 → 0.0096 (500), 0.0103 → 0.0108
        (2000), 0.0115 → 0.0113 (5000); jumps at 5000 nodes 0.10 → 0.24 % on seed 0.
    icp_iterations : ICP iterations of the first-frame initialisation.
    icp_normals : for a closed target (no boundary), match in that ICP and the first
        nearest-neighbour map only points whose normals agree (within 60°), so that a partial
        view cannot slide onto the target's far side (open targets: plain ICP; there the test
        rejected good pairs on the bent sample sheet, first map 0.032 → 0.111 √area).

    max_points : above this many rows, the intermediate ZoomOut steps work on a random subset
        of this size (areas rescaled) and only the final pointwise step uses every point.
        Measured (bench, per frame): 1000 nodes 102 → 53 ms, 5000 nodes 256 → 191 ms at 600
        instead of 1000, map error 0.010 → 0.012 √area. 0 = never subsample.
    track_fit_points : above this many tracked points, the tracking's final match ("smooth"
        tracking, whose matches only feed the low-pass displacement fit) is done for a random
        subset of this size (among all retrieved vertices) instead of all: at 5000 nodes the
        full 5000 × 5000 search cost ≈ 20 ms. 0 = all points. Measured (bench, 2000 nodes,
        seeds 0–3): a 600-point subset raised the drift 0.0103 → 0.0108 on average; 1000
        points (instead of all 2000): drift 0.0105 → 0.0107, map error 0.0120 → 0.0119; at
        5000 nodes, seeds 0–2, 2000 → 1000 points: drift 0.0117 → 0.0113, map error 0.0109 →
        0.0108, and the step ≈ 6 ms shorter.
    local_candidates : K of the local search in the pointwise steps of the map refinement
        (later frames): after the first step, each row is scored against the K nearest target
        vertices (in 3-D) of its previous match, moving to the best until that is the centre
        itself, instead of against every vertex; every 16th row is also searched among all
        vertices and one wrong match makes the step brute force (see
        :func:`tcmap_cli.mapping.nn.local_argmax`). Measured on the bench sheets (seeds 0–2):
        no match differs from brute force beyond float32 near-ties at 500 nodes, 0.005 % at
        2000–5000 (at 8: 0.03 % and 0.3–0.4 %). The tracking refinement stays brute force.
        0 = brute force always.
    """

    i_initial: int = 4
    i_update: int | None = None
    i_max: int = 30
    j_max: int | None = None
    step: int = 1
    slant: bool = True
    align: Literal["sign", "procrustes"] = "procrustes"
    warm: Literal["block", "pointwise"] = "pointwise"
    tracking: Literal["vertex", "smooth"] = "smooth"
    smooth_modes: int = 20
    boundary_weight: float = 0.0
    hidden_edge: float = 0.5
    hidden_far: float = 2.0
    occlusion_weight: float = 0.0
    occlusion_hide: float = -1.0
    strain_weight: float = 10.0
    isometric_tol: float = 0.15
    strain_tangential: float = 0.0
    isometric_tangential: float = 0.03
    isometric_closest: bool = True
    hidden_keep_map: bool = False
    hidden_map_weight: float = 1.0
    hidden_max_move: float = 0.05
    hidden_max_speed: float = 1.5
    track_hidden_weight: float = 0.0
    map_hold: float = 0.2
    map_hold_tol: float = 0.2
    max_speedup: float = 2.0
    extrinsic_weight: float = 3.0
    extrinsic_weight_isometric: float | None = None
    extrinsic_weight_symmetric: float | None = 6.0
    symmetric_tol: float = 0.1
    extrinsic_fit: Literal["rigid", "affine"] = "affine"
    extrinsic_spread_tol: float = 0.1
    first_extrinsic_weight: float = 1.0
    first_refits: int = 2
    first_refits_open: int = 0
    normal_weight: float = 0.1
    track_extrinsic_weight: float = 6.0
    track_noise_ref: float = 0.0016
    track_start: int | None = None
    track_step: int = 2
    eig_warm_start: bool = True
    eig_tol: float = 4e-2
    icp_iterations: int = 30
    icp_normals: bool = True
    max_points: int = 600
    track_fit_points: int = 1000
    local_candidates: int = 16

    def __post_init__(self) -> None:
        if not 0 < self.i_initial <= self.map_start < self.i_max:
            msg = (
                "need 0 < i_initial ≤ i_update < i_max, got "
                f"{self.i_initial}, {self.map_start}, {self.i_max}"
            )
            raise InputError(msg)
        if self.j_max is not None and self.j_max < self.i_max:
            msg = f"j_max ({self.j_max}) must be ≥ i_max ({self.i_max})"
            raise InputError(msg)
        if not 0 < self.track_from <= self.i_max:
            msg = f"track_start must be in [1, i_max], got {self.track_from}"
            raise InputError(msg)
        if min(self.step, self.track_step) < 1:
            msg = f"step and track_step must be ≥ 1, got {self.step}, {self.track_step}"
            raise InputError(msg)
        if self.align not in ("sign", "procrustes"):
            msg = f"align must be 'sign' or 'procrustes', got {self.align!r}"
            raise InputError(msg)
        if self.warm not in ("block", "pointwise"):
            msg = f"warm must be 'block' or 'pointwise', got {self.warm!r}"
            raise InputError(msg)
        if self.extrinsic_fit not in ("rigid", "affine"):
            msg = f"extrinsic_fit must be 'rigid' or 'affine', got {self.extrinsic_fit!r}"
            raise InputError(msg)
        if self.tracking not in ("vertex", "smooth"):
            msg = f"tracking must be 'vertex' or 'smooth', got {self.tracking!r}"
            raise InputError(msg)
        if not self.hidden_max_speed >= 0:
            msg = f"hidden_max_speed {self.hidden_max_speed}: must be >= 0 (0 = no limit)"
            raise InputError(msg)
        if not self.max_speedup >= 0:
            msg = f"max_speedup {self.max_speedup}: must be >= 0 (0 = no check)"
            raise InputError(msg)
        if not 0 <= self.track_hidden_weight <= 1:
            msg = f"track_hidden_weight {self.track_hidden_weight}: must be in [0, 1]"
            raise InputError(msg)
        if not self.track_noise_ref >= 0:
            msg = f"track_noise_ref {self.track_noise_ref}: must be >= 0 (0 = off)"
            raise InputError(msg)
        if not 0 <= self.extrinsic_spread_tol < 1:
            msg = f"extrinsic_spread_tol {self.extrinsic_spread_tol}: must be in [0, 1)"
            raise InputError(msg)
        if not (self.map_hold >= 0 and self.map_hold_tol >= 0):
            msg = f"map_hold {self.map_hold}, map_hold_tol {self.map_hold_tol}: must be >= 0"
            raise InputError(msg)
        if not self.hidden_max_move >= 0:
            msg = f"hidden_max_move {self.hidden_max_move}: must be >= 0 (0 = no limit)"
            raise InputError(msg)
        if not 0 < self.eig_tol < 1:
            msg = f"eig_tol must be in (0, 1), got {self.eig_tol}"
            raise InputError(msg)
        if self.first_refits < 0 or self.first_refits_open < 0:
            msg = f"first_refits {self.first_refits} / {self.first_refits_open}: must be >= 0"
            raise InputError(msg)
        if self.local_candidates < 0:
            msg = f"local_candidates must be ≥ 0, got {self.local_candidates}"
            raise InputError(msg)
        weights = (
            self.extrinsic_weight,
            self.first_extrinsic_weight,
            self.track_extrinsic_weight,
            self.normal_weight,
            *(
                w
                for w in (self.extrinsic_weight_isometric, self.extrinsic_weight_symmetric)
                if w is not None
            ),
        )
        if min(weights) < 0:
            msg = "extrinsic and normal weights must be ≥ 0"
            raise InputError(msg)
        if self.symmetric_tol < 0:
            msg = f"symmetric_tol must be ≥ 0 (a fraction), got {self.symmetric_tol}"
            raise InputError(msg)

    def map_extrinsic_weight(self, isometric: bool, turn_ambiguous: bool) -> float:
        """The weight of the map's extrinsic term for a deformation and a target of these kinds.

        ``extrinsic_weight`` 0 turns the term off for every kind (the paper's preset).
        """
        if self.extrinsic_weight == 0:
            return 0.0
        if turn_ambiguous and self.extrinsic_weight_symmetric is not None:
            return self.extrinsic_weight_symmetric
        if isometric and not turn_ambiguous and self.extrinsic_weight_isometric is not None:
            return self.extrinsic_weight_isometric
        return self.extrinsic_weight

    @property
    def map_start(self) -> int:
        """Basis size at which later frames' map refinement starts (``i_update`` resolved)."""
        if self.i_update is not None:
            return self.i_update
        return max(self.i_initial, self.i_max - 7)

    @property
    def track_from(self) -> int:
        """Basis size at which the tracking refinement starts (``track_start`` resolved)."""
        if self.track_start is not None:
            return self.track_start
        return max(self.i_initial, min(self.i_max // 2 + 1, self.i_max))

    @property
    def target_k(self) -> int:
        """Number of target eigenvectors to compute."""
        return self.j_max if self.j_max is not None else 2 * self.i_max

    @classmethod
    def literal(cls, **changes: object) -> MapperOptions:
        """The paper's Algorithm 1 as printed: sign alignment, block warm start, vertex tracking."""
        base: dict[str, object] = {
            "i_update": 5,
            "track_step": 1,
            "align": "sign",
            "warm": "block",
            "tracking": "vertex",
            "extrinsic_weight": 0.0,
            "first_extrinsic_weight": 0.0,
            "track_extrinsic_weight": 0.0,
        }
        base.update(changes)
        base.setdefault("track_start", base["i_update"])  # the paper tracks from I_update too
        return cls(**base)  # type: ignore[arg-type]

    @classmethod
    def from_preset(cls, name: str, **changes: object) -> MapperOptions:
        """Options of a named preset, with ``changes`` on top.

        ``default``: the measured-best variant (sub-vertex tracking, Procrustes alignment,
        pointwise warm start, affine extrinsic term). ``paper``: :meth:`literal`. ``fast``: the
        default with a ZoomOut step of 4 (the authors' code's value) in every refinement.
        """
        if name == "default":
            return cls(**changes)  # type: ignore[arg-type]
        if name == "paper":
            return cls.literal(**changes)
        if name == "fast":
            return cls(**{"step": 4, "track_step": 4, **changes})  # type: ignore[arg-type]
        msg = f"unknown preset {name!r} (choose from {', '.join(PRESETS)})"
        raise InputError(msg)
