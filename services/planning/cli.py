"""`brickwork plan BLUEPRINT [--greedy] [--png FILE] [--json]`."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from runtime import BrickworkError

from .blueprint import load_blueprint
from .config import PlannerConfig
from .plan import plan_wall, to_dict, to_text


def plan_command(
    blueprint: Annotated[
        Path, typer.Argument(help="Blueprint file (one line per layer, top first).")
    ],
    greedy: Annotated[
        bool, typer.Option("--greedy", help="Use the paper's greedy baseline.")
    ] = False,
    png: Annotated[
        Path | None, typer.Option("--png", help="Draw the wall, order and stands to this PNG.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    gap: Annotated[float, typer.Option(help="Gap between neighbouring bricks, m.")] = 0.0,
    reach: Annotated[float, typer.Option(help="Arm reach along the wall (t_x), m.")] = 0.675,
) -> None:
    """Plan the UGV wall: stands and bricks per stand, |S|, d_S, storage plan, orange segment."""
    try:
        if gap < 0 or reach <= 0:
            raise typer.BadParameter("--gap must be >= 0 and --reach > 0")
        bp = load_blueprint(blueprint)
        plan = plan_wall(bp, PlannerConfig(gap=gap, reach=reach, stand_offset=reach), greedy=greedy)
        if png is not None:
            from .render import render_plan, write_png  # OpenCV only when drawing

            try:
                write_png(render_plan(plan), str(png))
            except OSError as e:
                print(f"error: {png}: cannot write PNG: {e.strerror or e}", file=sys.stderr)
                raise typer.Exit(1) from None
    except BrickworkError as e:
        print(f"error: {e}", file=sys.stderr)
        raise typer.Exit(getattr(e, "exit_code", 1)) from None
    except typer.BadParameter as e:
        print(f"error: {e}", file=sys.stderr)
        raise typer.Exit(2) from None
    if as_json:
        print(json.dumps(to_dict(plan)))
    else:
        print(to_text(plan))
        if png is not None:
            print(f"picture: {png}")


def register(app: typer.Typer) -> None:
    """Add the `plan` command to the `brickwork` app."""
    app.command("plan")(plan_command)
