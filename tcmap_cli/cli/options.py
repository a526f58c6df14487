"""Options shared by several commands, defined once so names, defaults and help stay consistent.

- :func:`output_option`, :func:`overwrite_option`, :func:`quiet_option`: the output policy's
  options (``-o``, ``--overwrite``) and ``-q``, as every writing command spells them.
- :func:`nodes_option`: ``--nodes``, range-checked against the meshing limits.
- :func:`mapper_options`: the mapper's options; the command receives a ``MapperOptions`` as
  ``mapper``. Defaults live only in :class:`~tcmap_cli.mapping.options.MapperOptions`.
- :class:`TqdmProgress` and :func:`is_quiet`: the progress bar and the ``-q`` rule.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = [
    "TqdmProgress",
    "is_quiet",
    "mapper_options",
    "nodes_option",
    "output_option",
    "overwrite_option",
    "parse_int_list",
    "quiet_option",
]

F = TypeVar("F", bound=Callable[..., Any])


def parse_int_list(ctx: click.Context, param: click.Parameter, value: str) -> list[int]:
    """Click callback: ``"500,1000"`` → ``[500, 1000]`` (``""`` → ``[]``), each ≥ 1."""
    if value is None or str(value).strip() == "":
        return []
    try:
        out = [int(v) for v in str(value).split(",") if v.strip()]
    except ValueError as err:
        msg = f"expected comma-separated integers, got {value!r}"
        raise click.BadParameter(msg, ctx=ctx, param=param) from err
    if any(v < 1 for v in out):
        msg = f"values must be ≥ 1, got {value!r}"
        raise click.BadParameter(msg, ctx=ctx, param=param)
    return out


# ---------------------------------------------------------------------------- output policy


def output_option(
    help: str,
    *,
    dest: str = "out",
    required: bool = False,
    default: Path | None = None,
) -> Callable[[F], F]:
    """``-o/--output/--out PATH``, passed as ``dest``: the same spelling on every command."""
    # No ``default=None`` when there is none: click ≥ 8.3 takes an explicit None as a default
    # and then no longer enforces ``required`` (a missing -o reached the command as None).
    extra: dict[str, Any] = {} if default is None else {"default": default, "show_default": True}
    return click.option(
        "-o",
        "--output",
        "--out",
        dest,
        required=required,
        type=click.Path(path_type=Path),
        help=help,
        **extra,
    )


def overwrite_option(fn: F) -> F:
    """``--overwrite``: replace the outputs of an earlier run (never an input)."""
    return click.option(
        "--overwrite",
        is_flag=True,
        help="Replace the outputs of an earlier run (refused without it; never an input).",
    )(fn)


def quiet_option(fn: F) -> F:
    """``-q/--quiet`` on a command, counted: as ``tcmap -q`` (``-qq``)."""
    return click.option(
        "-q", "--quiet", count=True,
        help="No progress bar or notes; warnings still print (-qq: errors only). As `tcmap -q`.",
    )(fn)  # fmt: skip


def is_quiet(ctx: click.Context, kw: dict[str, Any]) -> bool:
    """Pop ``quiet`` from ``kw``: the command's ``-q`` (also silences the notes) or the group's."""
    import logging

    from tcmap_cli._log import quiet_level

    quiet = int(kw.pop("quiet", 0) or 0)
    if quiet:
        logging.getLogger("tcmap_cli").setLevel(quiet_level(quiet))
        return True
    return bool(ctx.find_root().params.get("quiet") or (ctx.obj or {}).get("quiet"))


class TqdmProgress:
    """A tqdm bar on stderr (frames/s), only on terminals; silenced by ``-q``.

    Implements the ``start(total)`` / ``update(row)`` progress protocol of the pipeline; ``row``
    may have a ``status`` (``"skipped"`` frames are counted in the bar's postfix).
    """

    def __init__(self, desc: str, quiet: bool) -> None:
        self.desc = desc
        self.quiet = quiet
        self.bar: tqdm[Any] | None = None
        self.skipped = 0

    def start(self, total: int | None) -> None:
        """Open the bar."""
        from tqdm import tqdm

        self.bar = tqdm(
            total=total,
            unit="frame",
            file=sys.stderr,
            disable=True if self.quiet else None,  # None: on terminals only
            desc=self.desc,
            leave=False,
            dynamic_ncols=True,
        )

    def update(self, row: Any = None) -> None:
        """Advance by one recording frame."""
        self.skipped += getattr(row, "status", "") == "skipped"
        if self.bar is not None:
            if self.skipped:
                self.bar.set_postfix(skipped=self.skipped, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        """Close the bar."""
        if self.bar is not None:
            self.bar.close()


# ---------------------------------------------------------------------------- meshing / mapper


def nodes_option(fn: F) -> F:
    """``--nodes N``: vertices per frame mesh, within the meshing limits (see MeshOptions)."""
    from tcmap_cli.perception.meshing import MAX_NODES, MIN_NODES, MeshOptions

    return click.option(
        "--nodes",
        type=click.IntRange(MIN_NODES, MAX_NODES),
        default=MeshOptions.nodes,
        show_default=True,
        help=f"Target vertices per frame mesh, reached within ±15 % ({MIN_NODES}–{MAX_NODES}).",
    )(fn)


def _default(name: str) -> Any:
    from tcmap_cli.mapping.options import MapperOptions

    return {f.name: f.default for f in dataclasses.fields(MapperOptions)}[name]


def mapper_options(fn: F) -> F:
    """Add the mapping options; the command receives a ``MapperOptions`` as ``mapper``.

    Every option defaults to None, meaning "the preset's value", so defaults are written once,
    in :class:`~tcmap_cli.mapping.options.MapperOptions`.
    """
    from tcmap_cli.mapping.options import PRESETS

    pos = click.IntRange(min=1)

    @click.option(
        "--preset",
        type=click.Choice(PRESETS),
        default="default",
        show_default=True,
        help="Mapper variant: the measured default, the paper's Algorithm 1 as printed "
        "(sign alignment, block warm start, vertex tracking, no extrinsic term), or fast "
        "(step 4).",
    )
    @click.option("--literal", is_flag=True, help="Same as --preset paper.")
    @click.option(
        "--i-initial",
        type=pos,
        default=None,
        help=f"Basis size the first frame's map starts at [{_default('i_initial')}].",
    )
    @click.option(
        "--i-update",
        type=pos,
        default=None,
        help="Basis size later frames' map refinement starts at [I_max − 7; paper 5].",
    )
    @click.option(
        "--i-max",
        type=click.IntRange(min=2),
        default=None,
        help=f"Final basis size I_max [{_default('i_max')}].",
    )
    @click.option(
        "--step", type=pos, default=None, help=f"ZoomOut increment of I [{_default('step')}]."
    )
    @click.option("--no-slant", is_flag=True, help="Classic J = I instead of the slanted J.")
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from tcmap_cli.mapping.options import MapperOptions

        names = ("i_initial", "i_update", "i_max", "step")
        changes: dict[str, object] = {n: kwargs[n] for n in names if kwargs[n] is not None}
        for name in names:
            del kwargs[name]
        if kwargs.pop("no_slant"):
            changes["slant"] = False
        preset = "paper" if kwargs.pop("literal") else kwargs.pop("preset")
        kwargs.pop("preset", None)
        # an InputError here (e.g. i_update ≥ i_max) is reported as one line, exit 2
        kwargs["mapper"] = MapperOptions.from_preset(preset, **changes)
        return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
