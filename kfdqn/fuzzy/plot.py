"""Pictures of a knowledge file: every input's membership functions over its universe,
and the knowledge's preferred action over two inputs (the "decision surface").

Both come as text for a terminal and as PNG (matplotlib, Agg backend, written to a
temp file in the target's folder and then moved into place, so a failed plot never
leaves half a file). Membership pictures need no torch; the surface does.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from kfdqn.atomic import atomic_open
from kfdqn.dsl import ast
from kfdqn.errors import KfdqnError
from kfdqn.fuzzy.reference import membership
from kfdqn.fuzzy.spec import membership_params

MARKERS = "●○◆◇■□▲△★☆"
"""Terminal symbols for the sets of one input, in declaration order."""

SHADES = " ░▒▓█"
"""Terminal shading of the decision margin, from undecided to certain."""

DPI = 100
MEMBERSHIP_WIDTH_IN = 8.0
MEMBERSHIP_ROW_IN = 2.5
SURFACE_SIZE_IN = (11.0, 4.5)


class PlotInputError(KfdqnError):
    """A plot option names an input the file does not have, or a bad value."""


def _input_named(tree: ast.KnowledgeFile, name: str, option: str) -> ast.Input:
    inputs = {i.name.text: i for i in tree.inputs}
    if name in inputs:
        return inputs[name]
    close = difflib.get_close_matches(name, list(inputs), n=3)
    hint = (f"did you mean {', '.join(close)}?" if close
            else f"the inputs are {', '.join(inputs) or '(none)'}")
    raise PlotInputError(f"{option} names no input {name!r}", hint=hint)


def selected_inputs(tree: ast.KnowledgeFile, name: str | None) -> list[ast.Input]:
    if name is None:
        return list(tree.inputs)
    return [_input_named(tree, name, "--input")]


def _mf_text(set_def: ast.SetDef) -> str:
    params = ", ".join(f"{v:g}" for v in membership_params(set_def.mf))
    return f"{set_def.mf.kind}({params})"


def curve(set_def: ast.SetDef, xs: Sequence[float]) -> list[float]:
    params = membership_params(set_def.mf)
    return [membership(set_def.mf.kind, params, x) for x in xs]


def grid(lo: float, hi: float, count: int) -> list[float]:
    if count == 1:
        return [(lo + hi) / 2]
    return [lo + (hi - lo) * i / (count - 1) for i in range(count)]


# --- memberships --------------------------------------------------------------


def render_memberships(
    tree: ast.KnowledgeFile, input_name: str | None = None, width: int = 64, height: int = 11
) -> str:
    """Each input's sets as a character plot over `[LO, HI]`, with a legend."""
    blocks: list[str] = []
    for inp in selected_inputs(tree, input_name):
        lo, hi = inp.lo.value, inp.hi.value
        xs = grid(lo, hi, width)
        canvas = [[" "] * width for _ in range(height)]
        for j, set_def in enumerate(inp.sets):
            marker = MARKERS[j % len(MARKERS)]
            for col, mu in enumerate(curve(set_def, xs)):
                row = round((1.0 - mu) * (height - 1))
                canvas[row][col] = marker
        lines = [f"{inp.name.text}  [{lo:g}, {hi:g}]"]
        for r, row in enumerate(canvas):
            level = 1.0 - r / (height - 1)
            label = f"{level:4.2f}" if r in (0, (height - 1) // 2, height - 1) else "    "
            lines.append(f"{label} ┤{''.join(row)}")
        lines.append("     └" + "─" * width)
        mid = f"{(lo + hi) / 2:g}"
        left, right = f"{lo:g}", f"{hi:g}"
        gap = width - len(left) - len(right) - len(mid)
        lines.append("      " + left + " " * (gap // 2) + mid + " " * (gap - gap // 2) + right)
        for j, set_def in enumerate(inp.sets):
            lines.append(f"      {MARKERS[j % len(MARKERS)]} {set_def.name.text} = "
                         f"{_mf_text(set_def)}")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def _atomic_png(fig, out: Path) -> Path:
    out = Path(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise PlotInputError(f"cannot write {out}: folder {folder} does not exist")
    with atomic_open(out) as handle:
        fig.savefig(handle, format="png", dpi=DPI)
    return out


def membership_png_size(n_inputs: int) -> tuple[int, int]:
    """Pixel size (width, height) of a membership PNG with `n_inputs` panels."""
    return round(MEMBERSHIP_WIDTH_IN * DPI), round(MEMBERSHIP_ROW_IN * n_inputs * DPI)


def save_memberships_png(tree: ast.KnowledgeFile, out: Path, input_name: str | None = None):
    """One panel per input, one curve per set; returns the path written."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    inputs = selected_inputs(tree, input_name)
    fig = Figure(figsize=(MEMBERSHIP_WIDTH_IN, MEMBERSHIP_ROW_IN * len(inputs)), dpi=DPI)
    axes = fig.subplots(len(inputs), 1, squeeze=False)[:, 0]
    for ax, inp in zip(axes, inputs, strict=True):
        xs = grid(inp.lo.value, inp.hi.value, 400)
        for set_def in inp.sets:
            ax.plot(xs, curve(set_def, xs), label=f"{set_def.name.text}: {_mf_text(set_def)}")
        ax.set_xlim(inp.lo.value, inp.hi.value)
        ax.set_ylim(-0.03, 1.05)
        ax.set_ylabel("membership")
        ax.set_title(inp.name.text, fontsize=10)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _atomic_png(fig, out)


# --- decision surface -----------------------------------------------------------


@dataclass
class Surface:
    x_name: str
    y_name: str
    xs: list[float]
    ys: list[float]
    action: list[list[int]]
    """[len(ys)][len(xs)]: the preferred action index (ties -> lowest)."""
    margin: list[list[float]]
    """[len(ys)][len(xs)]: best minus second-best score, 0 = undecided."""
    held: dict[str, float]
    action_names: list[str]


def parse_at(tree: ast.KnowledgeFile, pairs: Sequence[str]) -> dict[str, float]:
    """`["pole_angle=0.1", ...]` -> {input: value}."""
    held: dict[str, float] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep:
            raise PlotInputError(f"--at {pair!r}: expected NAME=VALUE",
                                 hint="e.g. --at cart_position=0.5")
        _input_named(tree, name.strip(), "--at")
        try:
            value = float(text)
        except ValueError:
            raise PlotInputError(f"--at {pair!r}: {text!r} is not a number") from None
        if value != value or value in (float("inf"), float("-inf")):
            raise PlotInputError(f"--at {pair!r}: the value must be a finite number")
        held[name.strip()] = value
    return held


def decision_surface(
    tree: ast.KnowledgeFile,
    knowledge,
    x_name: str,
    y_name: str,
    at: Mapping[str, float] | None = None,
    resolution: tuple[int, int] = (60, 24),
) -> Surface:
    """The knowledge's preferred action over inputs `x_name` x `y_name` (each over its
    universe); every other input is held at `at[name]`, else its universe's middle."""
    x_input = _input_named(tree, x_name, "--surface")
    y_input = _input_named(tree, y_name, "--surface")
    if x_name == y_name:
        raise PlotInputError("--surface needs two different inputs")
    held = {i.name.text: (i.lo.value + i.hi.value) / 2 for i in tree.inputs}
    held.update(at or {})
    xs = grid(x_input.lo.value, x_input.hi.value, resolution[0])
    ys = grid(y_input.lo.value, y_input.hi.value, resolution[1])
    names = knowledge.input_names
    base = torch.tensor([held[n] for n in names], dtype=knowledge.theta.dtype)
    points_BI = base.repeat(len(xs) * len(ys), 1)
    yy, xx = torch.meshgrid(
        torch.tensor(ys, dtype=base.dtype), torch.tensor(xs, dtype=base.dtype), indexing="ij"
    )
    points_BI[:, names.index(x_name)] = xx.reshape(-1)
    points_BI[:, names.index(y_name)] = yy.reshape(-1)
    with torch.no_grad():
        scores_BA = knowledge.scores_from_inputs(points_BI)
        probs_BA = torch.softmax(knowledge.score_scale * scores_BA, dim=-1)
        action_B = probs_BA.argmax(-1)
        if scores_BA.shape[1] > 1:
            top2_B2 = scores_BA.topk(2, dim=-1).values
            margin_B = top2_B2[:, 0] - top2_B2[:, 1]
        else:
            margin_B = torch.zeros_like(scores_BA[:, 0])
    shape = (len(ys), len(xs))
    return Surface(
        x_name, y_name, xs, ys,
        action_B.view(shape).tolist(), margin_B.view(shape).tolist(),
        {n: v for n, v in held.items() if n not in (x_name, y_name)},
        list(knowledge.action_names),
    )


def _action_symbol(index: int) -> str:
    return "0123456789abcdefghijklmnopqrstuvwxyz"[index] if index < 36 else "?"


def render_surface(surface: Surface) -> str:
    """The preferred action (one symbol per action) and, beside it, the margin shaded
    from blank (undecided) to full block (certain). y grows upwards."""
    lines = [f"preferred action over {surface.x_name} (→) × {surface.y_name} (↑)"]
    if surface.held:
        lines.append("held: " + ", ".join(f"{n}={v:g}" for n, v in surface.held.items()))
    width = len(surface.xs)
    top = max((m for row in surface.margin for m in row), default=0.0)
    for r in reversed(range(len(surface.ys))):
        actions = "".join(_action_symbol(a) for a in surface.action[r])
        shades = "".join(
            SHADES[min(len(SHADES) - 1, int(m / top * (len(SHADES) - 1) + 0.5))] if top > 0
            else SHADES[0]
            for m in surface.margin[r]
        )
        label = f"{surface.ys[r]:8.3g}" if r in (0, len(surface.ys) - 1) else " " * 8
        lines.append(f"{label} │{actions}│  │{shades}│")
    lines.append(" " * 9 + "└" + "─" * width + "┘  └" + "─" * width + "┘")
    left, right = f"{surface.xs[0]:g}", f"{surface.xs[-1]:g}"
    axis = left + " " * max(1, width - len(left) - len(right)) + right
    lines.append(" " * 10 + axis + "    " + axis)
    legend = ", ".join(f"{_action_symbol(i)} {n}" for i, n in enumerate(surface.action_names))
    lines.append(f"actions: {legend}")
    lines.append(f"margin (best score - second score): '{SHADES[0]}' 0 … '{SHADES[-1]}' "
                 f"{top:.3g} (the largest here)")
    return "\n".join(lines) + "\n"


def surface_png_size() -> tuple[int, int]:
    return round(SURFACE_SIZE_IN[0] * DPI), round(SURFACE_SIZE_IN[1] * DPI)


def save_surface_png(surface: Surface, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    n_actions = len(surface.action_names)
    fig = Figure(figsize=SURFACE_SIZE_IN, dpi=DPI)
    left, right = fig.subplots(1, 2)
    palette = matplotlib.colormaps["tab10"]
    colors = ListedColormap([palette(i % 10) for i in range(n_actions)])
    norm = BoundaryNorm([i - 0.5 for i in range(n_actions + 1)], n_actions)
    left.pcolormesh(surface.xs, surface.ys, surface.action, cmap=colors, norm=norm,
                    shading="nearest")
    left.legend(handles=[Patch(color=palette(i % 10), label=n)
                         for i, n in enumerate(surface.action_names)], fontsize=7, loc="best")
    left.set_title("preferred action", fontsize=10)
    mesh = right.pcolormesh(surface.xs, surface.ys, surface.margin, cmap="viridis",
                            vmin=0.0, shading="nearest")
    fig.colorbar(mesh, ax=right, label="best score - second score")
    right.set_title("margin", fontsize=10)
    for ax in (left, right):
        ax.set_xlabel(surface.x_name)
        ax.set_ylabel(surface.y_name)
    if surface.held:
        fig.suptitle("held: " + ", ".join(f"{n}={v:g}" for n, v in surface.held.items()),
                     fontsize=9)
    fig.tight_layout()
    return _atomic_png(fig, out)
