"""Benchmark (not collected by pytest): the loop's map near the target, offline and deterministic.

    OMP_NUM_THREADS=1 python tests/bench/bench_control_floor.py [--scenarios sheet-bend ...]
        [--seeds 0 1] [--hold 10] [--offsets 2] [--steps 12] [--set KEY=VALUE ...]

No robots and no control law. For each scenario and seed, the scenario's own path (ARAP along
its frames, rendered and perceived as ``--sim`` does, with the loop's mapper,
``control/mapper.py``; ``--set`` overrides its options) is mapped from the rest shape to the
target, whose last frame is then held for ``--hold`` more frames (fresh sensor noise). Printed:

- ``floor``: ‖e‖ at the target / ‖e‖ of the first frame, and ``snap``: the same for each
  tracked point's nearest target vertex (what snapping matches to vertices alone costs);
- ``ideal``: what a perfect Jacobian could do with this map. From the target (and from
  ``--offsets`` random gripper offsets, σ 6 mm and 3° per axis, reached in 6 frames), ``--steps``
  damped Gauss–Newton steps (α 0.7, damping 0.1 × the largest singular value) on ∂e/∂u taken
  through the mapper itself (central differences ±5 mm / ±2.9° per gripper axis, from the same
  mapper state and noise stream), each step rendered, perceived and mapped. The true error
  (simulated mesh against the target, / the initial one) at the start and at the end.

docs/control.md ("The map's floor near the target") has the figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

# the sibling bench script (run as a script, its folder is on sys.path)
from bench_control_sim import _override

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.control.config import load_config
from tcmap_cli.control.mapper import loop_mapper_options
from tcmap_cli.control.sim_source import SimShapeSource
from tcmap_cli.errors import FrameSkipped, MappingError, SpectralError
from tcmap_cli.sim.arap import ArapModel, rigid_transform
from tcmap_cli.sim.run import deform_along, to_camera
from tcmap_cli.sim.scenario import load_scenario

YAML = Path(__file__).resolve().parents[2] / "sample_data" / "irb120.yaml"
STEP_M, STEP_RAD = 0.005, 0.05  # the central differences' half-steps (5 mm, 2.9°)


class Placed:
    """A ``SimShapeSource`` whose object is placed (world vertices, gripper motions) directly.

    Uses the source's renderer, perceiver and mapper as ``observe`` does, without robots.
    """

    def __init__(self, scenario, seed: int, mapper_options) -> None:
        cfg = load_config(YAML)
        self.src = SimShapeSource(
            scenario, cfg.robots, lambda: {}, seed=seed, segment_options=cfg.perception,
            mapper_options=mapper_options,
        )  # fmt: skip
        self.scenario = scenario
        self.model = ArapModel(scenario.rest, [g.vertex_ids for g in scenario.grippers])

    def map(self, world, transforms):
        """Render, perceive and map the object at ``world`` (n, 3) m; the FrameResult or None."""
        src = self.src
        src._current, src._prev_t = world, transforms
        for attempt in range(src.retries + 1):
            try:
                res = src.mapper.step(src.perceiver.perceive(src._frame(attempt)).mesh)
            except (FrameSkipped, MappingError, SpectralError):
                continue
            src._k += 1
            return res
        src._k += 1
        return None

    def true_error(self, world) -> float:
        """‖V − V_target‖ (m) of the simulated mesh, camera frame."""
        return float(np.linalg.norm(to_camera(world, self.src.camera_pose) - self.src.true_target))

    def moved(self, transforms, du):
        """Gripper motions moved by ``du`` (6 per gripper: m, then a rotation vector in rad
        about the gripper's centre), world frame."""
        out = transforms.copy()
        for g, spec in enumerate(self.scenario.grippers):
            t = transforms[g]
            centre = t[:3, :3] @ self.scenario.rest.vertices[spec.vertex_ids].mean(0) + t[:3, 3]
            out[g] = rigid_transform(du[6 * g + 3 : 6 * g + 6], du[6 * g : 6 * g + 3], centre) @ t
        return out

    def newton_step(self, world, transforms):
        """Map the shape, then one damped Gauss–Newton action on ∂e/∂u through the mapper there.

        The differences are mapped from the state after that frame, which is then restored.
        """
        src = self.src
        base = self.map(world, transforms)  # the loop's observation of this shape
        if base is None:
            return np.zeros(6 * len(self.scenario.grippers))
        state, k = src.mapper.last, src._k
        cols = []
        for i in range(6 * len(self.scenario.grippers)):
            h = STEP_M if i % 6 < 3 else STEP_RAD
            e = []
            for sign in (1.0, -1.0):
                du = np.zeros(6 * len(self.scenario.grippers))
                du[i] = sign * h
                t2 = self.moved(transforms, du)
                src.mapper.last, src._k = state, k
                r = self.map(self.model.solve(t2, world, transforms), t2)
                e.append(r.error_vector if r is not None else base.error_vector)
            cols.append((e[0] - e[1]) / (2 * h))
        src.mapper.last, src._k = state, k
        jac = np.array(cols).T
        mu = 0.1 * np.linalg.svd(jac, compute_uv=False)[0]
        gram = jac.T @ jac + mu * mu * np.eye(jac.shape[1])
        return -np.linalg.solve(gram, jac.T @ base.error_vector)


def run(scenario_name: str, seed: int, args, opts) -> None:
    scenario = load_scenario(scenario_name)
    path = list(deform_along(scenario))
    placed = Placed(scenario, seed, opts)
    first = placed.map(path[0][1], path[0][0])
    e0 = float(np.linalg.norm(first.error_vector))
    t0 = placed.true_error(path[0][1])
    res = first
    for k in [*range(1, len(path)), *[len(path) - 1] * args.hold]:
        res = placed.map(path[k][1], path[k][0]) or res
    y = placed.src.mapper.target.vertices
    snap = np.linalg.norm(res.tracked_points - y[cKDTree(y).query(res.tracked_points)[1]])
    print(
        f"| {scenario_name} | {seed} | floor {np.linalg.norm(res.error_vector) / e0:.3f} | "
        f"snap {snap / e0:.3f} |",
        flush=True,
    )
    if args.steps <= 0:
        return
    transforms, world = path[-1]
    state, k = placed.src.mapper.last, placed.src._k
    rng = np.random.default_rng(1000 + seed)
    for start in range(args.offsets + 1):
        placed.src.mapper.last, placed.src._k = state, k
        g = len(scenario.grippers)
        du = np.concatenate(
            [np.concatenate([rng.normal(0, 0.006, 3), np.deg2rad(rng.normal(0, 3.0, 3))])
             for _ in range(g)]
        ) * (start > 0)  # fmt: skip
        cur, t = world.copy(), transforms
        for s in np.linspace(1 / 6, 1, 6):
            t2 = placed.moved(transforms, s * du)
            cur = placed.model.solve(t2, cur, t)
            t = t2
            placed.map(cur, t)
        begin = placed.true_error(cur) / t0
        for _ in range(args.steps):
            t2 = placed.moved(t, 0.7 * placed.newton_step(cur, t))
            cur = placed.model.solve(t2, cur, t)
            t = t2
        print(
            f"| {scenario_name} | {seed} | ideal from {'target' if start == 0 else 'offset'}: "
            f"true error {begin:.3f} → {placed.true_error(cur) / t0:.3f} |",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", nargs="+", default=["sheet-bend", "hat-lift", "beam-stretch"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--hold", type=int, default=10, help="frames held at the target")
    ap.add_argument("--offsets", type=int, default=2, help="random starts besides the target")
    ap.add_argument("--steps", type=int, default=12, help="Gauss–Newton steps (0 = floor only)")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                    help="override the loop's mapper options, e.g. --set extrinsic_weight=6")  # fmt: skip
    args = ap.parse_args()
    opts = _override(loop_mapper_options(), args.set)
    with single_thread_blas():
        for scenario in args.scenarios:
            for seed in args.seeds:
                run(scenario, seed, args, opts)


if __name__ == "__main__":
    main()
