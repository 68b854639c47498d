"""Checks of a tree against an environment's spaces: `obs[i]` and slices against the
observation shape, action indices against the Discrete action space, universes
against the finite observation bounds.

`EnvSpaces` is a plain value, so the checks need no env (and no gymnasium); only
`spaces_of(env)` looks at a gymnasium env, importing gymnasium inside the function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from kfdqn.dsl.ast import Abs, Feature, InputExpr, KnowledgeFile, ObsIndex, ObsSlice, Span
from kfdqn.dsl.codes import Code, declare
from kfdqn.dsl.diagnostics import Diagnostic

# The codes of the checks against an env (KFR306 and KFR307 are said where the header's
# env is looked up, kfdqn/envs/trust.py and `kfdqn lint`).
KFR301 = declare("KFR301", "error", "observation index out of range")
KFR302 = declare("KFR302", "error", "observation slice out of range")
KFR303 = declare("KFR303", "error", "action index outside the env's Discrete action space")
KFR304 = declare("KFR304", "warning", "universe reaches beyond the env's observation bounds")
KFR305 = declare(
    "KFR305", "error", "the env's spaces cannot be checked against (not Box / Discrete)"
)
KFR306 = declare(
    "KFR306", "error", "the header names an env that is unknown or cannot be built"
)
KFR307 = declare(
    "KFR307", "error", "the header names code (module:Name), which a rule file may not run"
)


@dataclass(frozen=True)
class EnvSpaces:
    """What the checks need to know of an env. `obs_shape` is None when the observation
    space is not a Box; `n_actions` is None when the action space is not Discrete."""

    obs_shape: tuple[int, ...] | None
    obs_low: tuple[float, ...]
    obs_high: tuple[float, ...]
    n_actions: int | None
    label: str = "the env"


def spaces_of(env: Any, label: str | None = None) -> EnvSpaces:
    """The spaces of a gymnasium env (or anything with gymnasium-style spaces)."""
    from gymnasium import spaces

    obs = env.observation_space
    act = env.action_space
    if label is None:
        spec = getattr(env, "spec", None)
        label = f"env '{spec.id}'" if spec is not None and getattr(spec, "id", None) else "the env"
    shape: tuple[int, ...] | None = None
    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()
    if isinstance(obs, spaces.Box):
        shape = tuple(int(n) for n in obs.shape)
        low = tuple(float(v) for v in obs.low.reshape(-1))
        high = tuple(float(v) for v in obs.high.reshape(-1))
    n_actions = None
    if isinstance(act, spaces.Discrete) and int(act.start) == 0:
        n_actions = int(act.n)
    return EnvSpaces(shape, low, high, n_actions, label)


_TOLERANCE = 1e-6  # float32 bounds (0.6 is stored as 0.6000000238…)


def check_spaces(
    tree: KnowledgeFile, spaces: EnvSpaces, filename: str = "<string>"
) -> list[Diagnostic]:
    out: list[Diagnostic] = []
    where = spaces.label

    def add(code: Code, message: str, span, help: str | None = None) -> None:
        out.append(Diagnostic.make(code, message, span, filename, help))

    flat = spaces.obs_shape is not None and len(spaces.obs_shape) == 1
    if spaces.obs_shape is None or not flat:
        what = "not a Box" if spaces.obs_shape is None else f"of shape {spaces.obs_shape}"
        span = tree.inputs[0].span if tree.inputs else tree.span
        add(
            KFR305,
            f"the observation space of {where} is {what}; inputs need a flat vector",
            span,
            "use an env whose observations are a 1-D Box (or flatten them with a wrapper)",
        )
    if spaces.n_actions is None:
        span = tree.actions[0].span if tree.actions else tree.span
        add(
            KFR305,
            f"the action space of {where} is not Discrete(n)",
            span,
            "KFDQN chooses among discrete actions",
        )
    if flat:
        size = spaces.obs_shape[0]  # type: ignore[index]
        for inp in tree.inputs:
            ok = _check_expr(inp.expr, size, where, add)
            if not ok:
                continue
            lo_b, hi_b = _bounds(inp.expr, spaces, size)
            lo, hi = inp.lo.value, inp.hi.value
            tol_lo = _TOLERANCE * max(1.0, abs(lo_b)) if math.isfinite(lo_b) else 0.0
            tol_hi = _TOLERANCE * max(1.0, abs(hi_b)) if math.isfinite(hi_b) else 0.0
            below = math.isfinite(lo_b) and lo < lo_b - tol_lo
            above = math.isfinite(hi_b) and hi > hi_b + tol_hi
            if below or above:
                add(
                    KFR304,
                    f"the universe [{lo:g}, {hi:g}] of input '{inp.name.text}' reaches beyond "
                    f"what {where} can observe there: [{lo_b:.6g}, {hi_b:.6g}]",
                    _join(inp.lo.span, inp.hi.span),
                    f"narrow the universe to [{max(lo, lo_b):.6g}, {min(hi, hi_b):.6g}]",
                )
    if spaces.n_actions is not None:
        for action in tree.actions:
            if action.index >= spaces.n_actions:
                add(
                    KFR303,
                    f"action '{action.name.text}' has index {action.index}, but {where} has "
                    f"{spaces.n_actions} actions (0..{spaces.n_actions - 1})",
                    action.index_span,
                    "use an index the env's Discrete action space has",
                )
    return out


def _join(a: Span, b: Span) -> Span:
    return Span(a.line, a.column, b.end_line, b.end_column, a.start, b.end)


def _check_expr(expr: InputExpr, size: int, where: str, add) -> bool:
    if isinstance(expr, ObsIndex):
        if not -size <= expr.index < size:
            add(
                KFR301,
                f"obs[{expr.index}] is out of range: {where} observes {size} values "
                f"(obs[0] .. obs[{size - 1}])",
                expr.span,
                f"use an index from 0 to {size - 1}",
            )
            return False
        return True
    if isinstance(expr, Abs):
        return _check_expr(expr.arg, size, where, add)
    assert isinstance(expr, Feature)
    s = expr.arg
    for bound in (s.start, s.stop):
        if bound is not None and not -size <= bound <= size:
            add(
                KFR302,
                f"the slice {_slice_text(s)} reaches past the {size} values {where} observes",
                s.span,
                f"slice bounds go from 0 to {size}",
            )
            return False
    if not _indices(s, size):
        add(
            KFR302,
            f"the slice {_slice_text(s)} selects no value of the {size} observed",
            s.span,
            None,
        )
        return False
    return True


def _slice_text(s: ObsSlice) -> str:
    return f"obs[{'' if s.start is None else s.start}:{'' if s.stop is None else s.stop}]"


def _indices(s: ObsSlice, size: int) -> list[int]:
    return list(range(size))[slice(s.start, s.stop)]


def _bounds(expr: InputExpr, spaces: EnvSpaces, size: int) -> tuple[float, float]:
    if isinstance(expr, ObsIndex):
        i = expr.index % size
        return spaces.obs_low[i], spaces.obs_high[i]
    if isinstance(expr, Abs):
        lo, hi = _bounds(expr.arg, spaces, size)
        if lo >= 0:
            return lo, hi
        if hi <= 0:
            return -hi, -lo
        return 0.0, max(-lo, hi)
    assert isinstance(expr, Feature)
    idx = _indices(expr.arg, size)
    return min(spaces.obs_low[i] for i in idx), max(spaces.obs_high[i] for i in idx)
