"""Options shared by several commands, defined once so names and help stay consistent."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import click

from tcmap_cli.errors import TcmapError

__all__ = ["mapper_options", "parse_int_list"]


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


def mapper_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Add the mapping options; the command receives a ``MapperOptions`` as ``mapper``."""
    from tcmap_cli.mapping.options import PRESETS

    @click.option(
        "--preset",
        type=click.Choice(PRESETS),
        default="default",
        show_default=True,
        help="Mapper variant: measured default, the paper as printed, or faster (step 4).",
    )
    @click.option("--i-initial", type=int, default=None, help="First-frame basis size [4].")
    @click.option(
        "--i-update", type=int, default=None, help="Later frames' start size [I_max − 10]."
    )
    @click.option("--i-max", type=int, default=None, help="Final basis size [30].")
    @click.option("--step", type=int, default=None, help="ZoomOut increment of I [1].")
    @click.option("--no-slant", is_flag=True, help="Classic J = I instead of the slanted J.")
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from tcmap_cli.mapping.options import MapperOptions

        changes = {
            name: kwargs.pop(name)
            for name in ("i_initial", "i_update", "i_max", "step")
            if kwargs.get(name) is not None
        }
        for name in ("i_initial", "i_update", "i_max", "step"):
            kwargs.pop(name, None)
        if kwargs.pop("no_slant"):
            changes["slant"] = False
        preset = kwargs.pop("preset")
        try:
            kwargs["mapper"] = MapperOptions.from_preset(preset, **changes)
        except TcmapError as err:
            raise click.UsageError(str(err)) from err
        return fn(*args, **kwargs)

    return wrapper
