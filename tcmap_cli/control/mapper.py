"""The time-consistent mapper as the control loop runs it."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tcmap_cli.mapping import MapperOptions

__all__ = ["loop_mapper_options"]


def loop_mapper_options() -> MapperOptions:
    """The mapper's options inside the control loop: the defaults with twelve changes.

    ``extrinsic_weight_isometric = 1.5`` and ``extrinsic_weight_symmetric = 6`` (the latter
    the pipeline's too): the map's 3-D term follows the kind of object (``MapperOptions``).
    Measured in the loop with the sample's return to the plateau's mean pose (bench below,
    seeds 0–7, sheet / hat / beam, against −94.4 / −93.3 / −84.1 % at weight 3): weight 1.5
    everywhere −95.1 / −86.1 / −79.5 %, weight 6 everywhere −84.3 / −95.4 / −83.5 % (two sheet
    runs broke down at −54 and −51 %). The sheet bends without stretch, where the spectral map
    is right by itself; the hat is a surface of revolution, about whose axis the spectral map
    can turn (its turn, docs/control.md), and the 3-D term holds it; the stretched beam keeps
    3 (but on seed 3, whose first view reads as isometric). On seeds 8–15 the sheet at 1.5
    gave −95.4 % (−94.5 % at 3), the hat at 6 −94.2 % (−92.1 %).

    ``track_start = 10`` (I_max // 3): the tracking as the loop's figures were measured (the
    pipeline starts it at 16; the loop's runs are chaotic in any mapper change, so that was not
    measured here). ``i_update = 20`` (I_max − 10) and ``hidden_max_speed = 0``: the map
    refinement starts, and hidden points move, as they did when the loop's figures were measured; the pipeline's
    later defaults (a start at I_max − 7, ≈ 0.7 ms of a 40–60 ms iteration; hidden points'
    moves limited by the visible ones') were measured on recordings; in the loop (as below,
    against −84.8 / −83.4 / −76.0 %) they gave −85.3 / −80.1 / −71.7 % (``i_update = None``)
    and −86.1 / −74.7 / −75.7 % (``hidden_max_speed = 1.5``), the beam or the hat worse.
    ``first_refits_open = 2`` for the same reason: the first frame's affine re-fits on an open
    target, as when the loop was measured (the pipeline drops them there, measured on
    recordings; not measured in the loop). ``max_speedup = 0`` for the same reason: the
    rejection of a fit much faster than the last frames' (measured on the recordings, where it
    fires only on the occluded stress sheet)
    was not measured in the loop, where a commanded start from rest is a true speed-up.
    ``extrinsic_spread_tol = 0``: keeping the extent of the extrinsic term's images (on
    recordings a beam bending 0.8 m away 0.079 → 0.037 √area, the rest unchanged) measured in
    the loop as below at 0.1: −90.4 / −80.2 / −76.7 % against −90.7 / −85.4 / −75.9 %, the
    hat worse in six seeds of eight. ``track_extrinsic_weight = 3``, ``track_hidden_weight = 1``
    and ``track_noise_ref = 0``: the tracking's 3-D term as the loop's figures were measured
    (the stronger, noise-following term without hidden points' area, measured on recordings:
    held-out scenes 0.044 → 0.037 √area; in the loop, seeds 0–7 against −93.5 / −89.6 /
    −84.6 %: −92.7 / −90.3 / −58.1 %, with ``map_hold = 0.2`` too −93.1 / −90.0 / −63.1 %, the
    beam's seed 3 ending 56 and 45 % above its start; ``docs/control.md``).

    The other two were measured in the closed loop (``tests/bench/bench_control_sim.py``, seeds 0–7,
    mean true-error reduction, sheet / hat / beam; see the README):

    - ``hidden_max_move = 0``: hidden points' images move freely. The limit keeps exported maps
      consistent (the occluded stress sheet: jumps 0.6–0.8 → 0.1–0.2 %), but in the loop it
      cost the hat 14 points (−79.7 → −65.7 %; sheet −85.2 → −87.9, beam −76.3 → −74.4).
    - ``local_candidates = 0``: the map steps search all target points. With the local search
      the loop gave −80.9 / −75.6 / −72.5 % against −85.2 / −79.7 / −76.3 % (no damping) and
      −87.5 / −79.5 / −72.1 % against −84.8 / −83.5 / −76.0 % (damping 0.1): worse in five of
      six comparisons, for ≈ 1 ms of a 40–60 ms iteration.

    The loop keeps the pipeline's ``isometric_tol`` (0.15: the strain fit in every frame of a
    bending sequence, with its tangential anchor and closest-point data). Before the anchor it
    cost the sample's loop −91 → −71 %, so the loop ran with it off; with both, over seeds 0–7
    against it off: −90.7 / −85.4 / −75.9 % against −84.8 / −83.4 / −76.0 % (the sheet better
    in 6 seeds of 8, seed 2 −62.0 → −94.0 %; the hat better in 6 of 8 but seed 0 −92.5 → −73.0 %;
    the beam, whose target is not within 15 % of its first view's area, the same but seed 3,
    −80.8 → −80.4 %).

    ``normal_weight`` stays at the default: it acts only on a closed target mesh (``--target``
    a solid's surface), and the simulated scenarios' loops map to a camera view of the target
    configuration (an open mesh), so no run measured here changes.

    Kept at the defaults after measuring the same way (with ``isometric_tol = 0``) against
    −84.8 / −83.4 / −76.0 %:
    ``extrinsic_fit = "affine"`` (rigid: −81.7 / −76.7 / −48.4 %, the beam's stretch fought) and
    ``extrinsic_weight = 3`` (1.5: −89.5 / −82.6 / −74.9 %, the sheet better in all eight seeds,
    the others not; 6: −82.6 / −80.7 / −72.3 %).
    """
    from tcmap_cli.mapping import MapperOptions  # imported when a loop starts, not with the CLI

    return MapperOptions(i_update=20, track_start=10, hidden_max_move=0.0, hidden_max_speed=0.0,
                         max_speedup=0.0, local_candidates=0,
                         extrinsic_spread_tol=0.0, track_extrinsic_weight=3.0,
                         track_hidden_weight=1.0, track_noise_ref=0.0,
                         map_hold=0.0, extrinsic_weight_isometric=1.5,
                         extrinsic_weight_symmetric=6.0, first_refits_open=2)  # fmt: skip
