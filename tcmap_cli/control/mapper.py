"""The time-consistent mapper as the control loop runs it."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tcmap_cli.mapping import MapperOptions

__all__ = ["loop_mapper_options"]


def loop_mapper_options() -> MapperOptions:
    """The mapper's options inside the control loop: hidden points' images move freely.

    The defaults with ``hidden_max_move = 0``. The limit keeps exported maps consistent (the
    occluded stress sheet: jumps 0.6–0.8 → 0.1–0.2 %), but in the closed loop it cost the hat
    14 points of true-error reduction over eight seeds (−79.7 → −65.7 %; sheet −85.2 → −87.9,
    beam −76.3 → −74.4): see the README.
    """
    from tcmap_cli.mapping import MapperOptions  # imported when a loop starts, not with the CLI

    return MapperOptions(hidden_max_move=0.0)
