"""Exact membership parameters: find the text that compiles back to a learned value.

Some membership parameters are not stored as written: a gaussian's sigma and a
trapezoid's widths are kept through a softplus (so that they stay positive while they
learn). The shortest float32 text of such a learned value can compile back one float32
step away, and a sigma one step off moves a score by more than 1e-6. For those values
this module searches the text that compiles to the learned value exactly, using the
compiler itself as the oracle: a one-set file is compiled for each candidate (the same
code path as the whole file, and no knowledge of how the module stores its parameters).
The text map is monotonic in each parameter, so a bisection over float64 values finds
the interval that hits the value, and the shortest digits inside it are written.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from kfdqn.dsl import ast
from kfdqn.fuzzy import compile_knowledge

_BISECTION_STEPS = 80


def _one_set_file(kind: str, values: dict[str, float]) -> ast.KnowledgeFile:
    names = ast.MEMBERSHIP_PARAMS[kind]
    mf = ast.MembershipFn(kind, tuple(ast.Param(ast.Number(values[n])) for n in names))
    x, s, a, t = ast.Name("x"), ast.Name("s"), ast.Name("a"), ast.Name("t")
    return ast.KnowledgeFile((
        ast.Input(x, ast.ObsIndex(0), ast.Number(-1.0), ast.Number(1.0), (ast.SetDef(s, mf),)),
        ast.Action(a, 0),
        ast.OutputBlock((ast.OutputTerm(t, ast.Number(0.0)),), t),
        ast.Rule(ast.Is(x, s), (ast.Consequent(a, t),)),
    ))


def compiled_params(kind: str, values: dict[str, float], dtype) -> dict[str, float]:
    """The effective parameters a set written with `values` compiles to."""
    module = compile_knowledge(_one_set_file(kind, values), learn_memberships=True, dtype=dtype)
    return module.learned_values().memberships[("x", "s")]


def _search(read: Callable[[float], float], target: float) -> float | None:
    """A float64 x with read(x) == target, read non-decreasing; None if none is found."""
    step = max(abs(target), 1e-30) * 2.0 ** -20
    lo, hi = target - step, target + step
    for _ in range(40):  # widen until the bracket holds the target
        if read(lo) <= target <= read(hi):
            break
        lo, hi = lo - (target - lo), hi + (hi - target)
    else:
        return None
    for _ in range(_BISECTION_STEPS):
        mid = (lo + hi) / 2
        if not lo < mid < hi:  # no float64 left between them
            break
        got = read(mid)
        if got == target:
            return mid
        if got < target:
            lo = mid
        else:
            hi = mid
    return None


def _shortest_text(x: float, read: Callable[[float], float], target: float) -> str:
    for digits in range(8, 18):
        text = f"{x:.{digits}g}"
        if read(float(text)) == target:
            return text
    return repr(x)


def _tied_groups(kind: str, written: dict[str, float]) -> list[list[str]]:
    """The parameters in order, corners that coincide (a zero width: a shoulder, a
    triangle's peak) grouped: they are one point and must stay one."""
    groups: list[list[str]] = []
    for name in ast.MEMBERSHIP_PARAMS[kind]:
        if (kind in ("triangle", "trapezoid") and groups
                and written[groups[-1][-1]] == written[name]):
            groups[-1].append(name)
        else:
            groups.append([name])
    return groups


def exact_texts(
    kind: str,
    written: dict[str, float],
    texts: dict[str, str],
    target: dict[str, float],
    dtype,
) -> dict[str, str]:
    """Texts for the parameters of one set so that it compiles to `target` exactly.

    `written` holds the values as the exported file writes them now (`texts` their
    text); parameters are settled in order, each with the earlier ones fixed (a
    trapezoid's corners are stored as differences), coinciding corners together.
    Returns only the texts that change; a parameter no text reaches keeps its float32
    text (the exporter's tolerance check still applies to it)."""
    values = dict(written)
    changed: dict[str, str] = {}
    for group in _tied_groups(kind, written):
        name = group[0]
        if compiled_params(kind, values, dtype)[name] == target[name]:
            continue

        def read(x: float, group: list[str] = group) -> float:
            try:
                return compiled_params(kind, {**values, **dict.fromkeys(group, x)}, dtype)[group[0]]
            except ValueError:  # out of order or not positive: beyond that side
                return -math.inf if x < target[group[0]] else math.inf

        x = _search(read, target[name])
        if x is None or not math.isfinite(x):
            continue
        text = _shortest_text(x, read, target[name])
        for member in group:
            if text != texts.get(member):
                changed[member] = text
            values[member] = float(text)
    return changed
