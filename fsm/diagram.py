"""Pictures of a machine: its diagram from the transition table (mermaid text, no dependency;
DOT, rendered to PNG when graphviz's `dot` is installed) and a state timeline PNG drawn with
OpenCV from the store's transition log or from a recording of `bw/<robot>/fsm/state`.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

from fsm.machine import SEP, MissionMachine, leaf_names

PALETTE = [(90, 90, 90), (200, 120, 40), (60, 160, 60), (180, 60, 160), (40, 120, 220),
           (40, 40, 200), (160, 160, 40), (120, 60, 20), (20, 140, 140)]  # BGR, one per group  # fmt: skip


def _id(state: str) -> str:
    return state.replace(SEP, "__")


def mermaid(machine: type[MissionMachine], current: str | None = None) -> str:
    """`stateDiagram-v2` text of the machine's table; `current` is highlighted."""
    out = ["stateDiagram-v2", "    [*] --> idle"]
    for group, leaves in machine.GROUPS.items():
        if not group:
            continue
        out.append(f"    state {group} {{")
        out += [f"        {_id(group + SEP + leaf)} : {leaf}" for leaf in leaves]
        out.append("    }")
    out.append("    any : any state")
    for trigger, source, dest in machine.TRANSITIONS:
        for src in [source] if isinstance(source, str) else source:
            out.append(f"    {'any' if src == '*' else _id(src)} --> {_id(dest)} : {trigger}")
    out.append("    done --> [*]")
    out.append("    classDef current fill:#f96,stroke:#333,stroke-width:3px")
    if current:
        out.append(f"    class {_id(current)} current")
    return "\n".join(out) + "\n"


def dot(machine: type[MissionMachine], current: str | None = None) -> str:
    out = ["digraph fsm {", "  rankdir=LR; node [shape=box, style=rounded, fontsize=10];"]
    for group, leaves in machine.GROUPS.items():
        if group:
            out.append(f'  subgraph cluster_{group} {{ label="{group}";')
        for leaf in leaves:
            full = group + SEP + leaf if group else leaf
            fill = ', style="rounded,filled", fillcolor="#ff9966"' if full == current else ""
            out.append(f'    "{full}" [label="{leaf}"{fill}];')
        if group:
            out.append("  }")
    for trigger, source, dest in machine.TRANSITIONS:
        src = "any state" if source == "*" else source
        out.append(f'  "{src}" -> "{dest}" [label="{trigger}", fontsize=8];')
    out.append("}")
    return "\n".join(out) + "\n"


def render_dot(text: str, png: Path) -> bool:
    """Render DOT to PNG with graphviz; False when `dot` is not installed."""
    exe = shutil.which("dot")
    if exe is None:
        return False
    subprocess.run([exe, "-Tpng", "-o", str(png)], input=text.encode(), check=True, timeout=60)
    return True


def transitions_from_mcap(path: Path, robot: str | None = None) -> list[tuple[float, str, str]]:
    """(stamp, state, event) of every MachineState on a `.../fsm/state` topic in a recording."""
    import msgspec
    from mcap.reader import make_reader

    out = []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if not channel.topic.endswith("fsm/state") or (
                robot and f"/{robot}/" not in f"/{channel.topic}"
            ):
                continue
            if channel.message_encoding == "json":
                m = json.loads(message.data)
            else:
                m = msgspec.msgpack.decode(message.data)
            out.append((float(m["stamp"]), m["state"], m["event"]))
    return out


def timeline_png(machine: type[MissionMachine], rows: list[tuple[float, str, str]], png: Path,
                 width: int = 1600) -> None:  # fmt: skip
    """One row per state, a bar while the machine was in it; red lines mark restarts."""
    import cv2
    import numpy as np

    states = list(leaf_names(machine.GROUPS))
    row_h, left, top = 16, 230, 30
    h = top + row_h * len(states) + 40
    img = np.full((h, width, 3), 255, np.uint8)
    if not rows:
        cv2.putText(
            img, "no transitions", (left, top + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1
        )
        cv2.imwrite(str(png), img)
        return
    t0, t1 = rows[0][0], max(rows[-1][0], rows[0][0] + 1e-3)
    span = (t1 - t0) * 1.02
    x_of = lambda t: int(left + (t - t0) / span * (width - left - 20))  # noqa: E731
    for i, s in enumerate(states):
        y = top + i * row_h
        if i % 2 == 0:
            cv2.rectangle(img, (left, y), (width - 20, y + row_h - 1), (245, 245, 245), -1)
        cv2.putText(
            img, s, (5, y + row_h - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (40, 40, 40), 1, cv2.LINE_AA
        )
    colours = {g: PALETTE[i % len(PALETTE)] for i, g in enumerate(machine.GROUPS)}
    for (t, state, event), nxt in zip(rows, rows[1:] + [(t1, "", "")], strict=True):
        if state not in states:
            continue
        y = top + states.index(state) * row_h
        group = state.split(SEP)[0] if SEP in state else ""
        x0, x1 = x_of(t), max(x_of(nxt[0]), x_of(t) + 2)
        cv2.rectangle(img, (x0, y + 2), (x1, y + row_h - 3), colours.get(group, (0, 0, 0)), -1)
        if event == "restart":
            cv2.line(img, (x0, top - 5), (x0, top + row_h * len(states)), (0, 0, 255), 1)
    base = top + row_h * len(states) + 15
    for k in range(6):
        t = t0 + span * k / 5
        cv2.putText(img, f"{t - t0:.1f} s", (x_of(t) - 10, base + 10), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1, cv2.LINE_AA)  # fmt: skip
    restarts = sum(1 for r in rows if r[2] == "restart")
    title = f"{machine.robot} machine: {len(rows)} transitions, {restarts} restarts (red)"
    cv2.putText(img, title, (left, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(png), img)


def store_rows(transitions: list[Any]) -> list[tuple[float, str, str]]:
    return [(t.t, t.dest, t.event) for t in transitions]
