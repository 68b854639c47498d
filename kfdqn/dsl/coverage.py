"""Numeric checks on an error-free tree: does each input's universe have a set that
covers it, and is there a region of the input box where no rule fires strongly?

Both are warnings, both are deterministic (a fixed grid per input, and a fixed-seed
sample of the box), and both use numpy only (no torch).

- KFR206: on a grid of `GRID` points across an input's universe, the largest membership
  of its sets drops below `COVER_THRESHOLD`.
- KFR207: on `SAMPLES` points drawn uniformly from the box of all universes, the
  strongest rule's firing, taken per condition (the n-th root of a rule with n
  conditions, so long rules are not penalised for being long), stays below
  `FIRE_THRESHOLD` at some point.
"""

from __future__ import annotations

import math
import random
from typing import Any

from kfdqn.dsl.ast import And, Antecedent, Input, Is, KnowledgeFile, MembershipFn, Not
from kfdqn.dsl.checks import Context, register
from kfdqn.dsl.codes import declare
from kfdqn.dsl.diagnostics import Diagnostic
from kfdqn.dsl.semantics import bind_params, condition_key

KFR206 = declare("KFR206", "warning", "part of an input's universe is covered by no set")
KFR207 = declare("KFR207", "warning", "a region of the input box where no rule fires strongly")

GRID = 257
COVER_THRESHOLD = 0.2
SAMPLES = 512
FIRE_THRESHOLD = 0.2
SEED = 0


def membership(np: Any, mf: MembershipFn, x: Any) -> Any:
    """μ(x) for an array x, exactly as the language contract defines the four shapes."""
    p = bind_params(mf)
    assert p is not None, "membership() needs a checked set"
    if mf.kind == "gaussian":
        return np.exp(-0.5 * ((x - p["center"]) / p["sigma"]) ** 2)
    if mf.kind == "sigmoid":
        z = np.clip(-p["slope"] * (x - p["center"]), -60.0, 60.0)
        return 1.0 / (1.0 + np.exp(z))
    if mf.kind == "triangle":
        return np.minimum(_up(np, x, p["a"], p["b"]), _down(np, x, p["b"], p["c"]))
    return np.minimum(_up(np, x, p["a"], p["b"]), _down(np, x, p["c"], p["d"]))


def _up(np: Any, x: Any, a: float, b: float) -> Any:
    if a == b:  # left shoulder: 1 everywhere up to b
        return np.ones_like(x)
    return np.clip((x - a) / (b - a), 0.0, 1.0)


def _down(np: Any, x: Any, c: float, d: float) -> Any:
    if c == d:  # right shoulder
        return np.ones_like(x)
    return np.clip((d - x) / (d - c), 0.0, 1.0)


def membership_scalar(mf: MembershipFn, x: float) -> float:
    """μ(x) for one float; the same shapes as `membership`, without numpy."""
    p = bind_params(mf)
    assert p is not None, "membership_scalar() needs a checked set"
    if mf.kind == "gaussian":
        z = (x - p["center"]) / p["sigma"]
        return math.exp(-0.5 * z * z)
    if mf.kind == "sigmoid":
        z = min(60.0, max(-60.0, -p["slope"] * (x - p["center"])))
        return 1.0 / (1.0 + math.exp(z))
    if mf.kind == "triangle":
        a, b, c, d = p["a"], p["b"], p["b"], p["c"]
    else:
        a, b, c, d = p["a"], p["b"], p["c"], p["d"]
    up = 1.0 if a == b else min(1.0, max(0.0, (x - a) / (b - a)))
    down = 1.0 if c == d else min(1.0, max(0.0, (d - x) / (d - c)))
    return min(up, down)


def _hedged_scalar(mu: float, atom: Is) -> float:
    for hedge in reversed(atom.hedges):
        mu = mu * mu if hedge == "very" else math.sqrt(mu)
    return 1.0 - mu if atom.negated else mu


def _hedged(np: Any, mu: Any, atom: Is) -> Any:
    for hedge in reversed(atom.hedges):  # innermost-last: `very somewhat x` = very(somewhat(x))
        mu = mu * mu if hedge == "very" else np.sqrt(mu)
    return 1.0 - mu if atom.negated else mu


@register(KFR206, KFR207, stage="coverage")
def check_coverage_of(ctx: Context) -> None:
    """The numeric checks, as a registered check (on a tree without errors)."""
    ctx.out += check_coverage(ctx.tree, ctx.filename, ctx.keys)


def check_coverage(
    tree: KnowledgeFile, filename: str, keys: list[object] | None = None
) -> list[Diagnostic]:
    """KFR206 and KFR207. `keys` are the rules' condition keys when the caller already
    has them (analysis.condition_key)."""
    inputs = tree.inputs
    rules = tree.rules
    if not inputs or not rules:
        return []
    out: list[Diagnostic] = []
    for inp in inputs:
        if not inp.sets:
            continue
        lo, hi = inp.lo.value, inp.hi.value
        xs = [lo + (hi - lo) * i / (GRID - 1) for i in range(GRID)]
        top = [max(membership_scalar(s.mf, x) for s in inp.sets) for x in xs]
        lowest = min(top)
        if lowest < COVER_THRESHOLD:
            low = [x for x, t in zip(xs, top, strict=True) if t < COVER_THRESHOLD]
            out.append(
                Diagnostic.make(
                    KFR206,
                    f"no set of input '{inp.name.text}' reaches {COVER_THRESHOLD:g} between "
                    f"{min(low):.4g} and {max(low):.4g} (lowest {lowest:.3g} at "
                    f"{xs[top.index(lowest)]:.4g})",
                    inp.name.span,
                    filename,
                    "widen the neighbouring sets or add one there",
                )
            )
    out += _dead_regions(tree, filename, keys)
    return out


PYTHON_BUDGET = 60_000
"""Up to this many (sample × condition) evaluations the dead-region check runs in plain
Python; above it, numpy (whose import alone costs more than a small file's check)."""


def sample_points(used: list[Input]) -> list[list[float]]:
    """The fixed-seed sample of the input box, one row per sample."""
    rng = random.Random(SEED)
    bounds = [(i.lo.value, i.hi.value) for i in used]
    return [[lo + (hi - lo) * rng.random() for lo, hi in bounds] for _ in range(SAMPLES)]


def _dead_regions(
    tree: KnowledgeFile, filename: str, keys: list[object] | None = None
) -> list[Diagnostic]:
    rules = tree.rules
    if keys is None:
        keys = [condition_key(r.antecedent) for r in rules]
    or_max = any(
        o.name.text.lower() == "or" and o.value.text.lower() == "max" for o in tree.options
    )
    # Rules that say the same thing fire the same: evaluate each condition once.
    conditions: dict[object, tuple[Antecedent, float]] = {}
    for rule, key in zip(rules, keys, strict=True):
        weight = rule.weight.value if rule.weight is not None else 1.0
        if (key, weight) not in conditions:
            conditions[(key, weight)] = (rule.antecedent, weight)
    named: set[str] = set()
    work = 0
    for antecedent, _ in conditions.values():
        atoms = _atom_list(antecedent)
        named.update(a.input.text for a in atoms)
        work += SAMPLES * len(atoms)
    used = [i for i in tree.inputs if i.name.text in named]
    if not used:
        return []
    points = sample_points(used)
    if work <= PYTHON_BUDGET:
        best = _best_python(tree, used, points, list(conditions.values()), or_max)
    else:
        best = _best_numpy(tree, used, points, list(conditions.values()), or_max)
    weak = [b < FIRE_THRESHOLD for b in best]
    if not any(weak):
        return []
    worst = min(range(SAMPLES), key=best.__getitem__)
    where = ", ".join(f"{i.name.text}={points[worst][k]:.4g}" for k, i in enumerate(used))
    share = sum(weak) / SAMPLES
    return [
        Diagnostic.make(
            KFR207,
            f"in {share:.0%} of the input box no rule fires strongly (per-condition "
            f"strength below {FIRE_THRESHOLD:g}); weakest near {where}",
            tree.rules[0].span,
            filename,
            "add a rule for that region, or widen the sets it lies between",
        )
    ]


def _best_python(
    tree: KnowledgeFile,
    used: list[Input],
    points: list[list[float]],
    conditions: list[tuple[Antecedent, float]],
    or_max: bool,
) -> list[float]:
    """Per sample, the strongest per-condition firing over all rules (plain Python)."""
    mu: dict[tuple[str, str], list[float]] = {}
    for k, inp in enumerate(used):
        for s in inp.sets:
            mu[(inp.name.text, s.name.text)] = [membership_scalar(s.mf, p[k]) for p in points]
    best = [0.0] * SAMPLES
    for antecedent, weight in conditions:
        firing = _evaluate_python(antecedent, mu, or_max)
        root = 1.0 / len(_atom_list(antecedent))
        best = [
            max(b, (weight * f) ** root if f > 0.0 else 0.0)
            for b, f in zip(best, firing, strict=True)
        ]
    return best


def _evaluate_python(a: Antecedent, mu: dict, or_max: bool) -> list[float]:
    if isinstance(a, Is):
        return [_hedged_scalar(m, a) for m in mu[(a.input.text, a.set.text)]]
    if isinstance(a, Not):
        return [1.0 - v for v in _evaluate_python(a.operand, mu, or_max)]
    values = [_evaluate_python(o, mu, or_max) for o in a.operands]
    result = values[0]
    for v in values[1:]:
        if isinstance(a, And):
            result = [x * y for x, y in zip(result, v, strict=True)]
        elif or_max:
            result = [max(x, y) for x, y in zip(result, v, strict=True)]
        else:
            result = [x + y - x * y for x, y in zip(result, v, strict=True)]
    return result


def _best_numpy(
    tree: KnowledgeFile,
    used: list[Input],
    points: list[list[float]],
    conditions: list[tuple[Antecedent, float]],
    or_max: bool,
) -> list[float]:
    """The same as `_best_python`, vectorised; plain conjunctions (the common case) are
    summed in log space."""
    import numpy as np

    points_SI = np.array(points, dtype=np.float64)
    mu: dict[tuple[str, str], Any] = {}
    for k, inp in enumerate(used):
        for s in inp.sets:
            mu[(inp.name.text, s.name.text)] = membership(np, s.mf, points_SI[:, k])
    atom_col: dict[tuple, int] = {}
    atom_logs: list[Any] = []
    plain_cols: list[list[int]] = []
    plain_weight: list[float] = []
    best_S = np.zeros(SAMPLES)
    for antecedent, weight in conditions:
        atoms = _plain_atoms(antecedent)
        if atoms is None:
            firing = np.maximum(_evaluate(np, antecedent, mu, or_max) * weight, 0.0)
            best_S = np.maximum(best_S, firing ** (1.0 / len(_atom_list(antecedent))))
            continue
        cols = []
        for a in atoms:
            akey = (a.input.text, a.set.text, a.hedges, a.negated)
            if akey not in atom_col:
                atom_col[akey] = len(atom_logs)
                hedged = _hedged(np, mu[(a.input.text, a.set.text)], a)
                atom_logs.append(np.log(np.maximum(hedged, 1e-300)))
            cols.append(atom_col[akey])
        plain_cols.append(cols)
        plain_weight.append(weight)
    if plain_cols:
        # Per rule: the mean of its atoms' logs (and its weight's), as rows of atom logs
        # gathered and summed, a block of rules at a time (no matrix product: numpy's
        # BLAS would spend more CPU time on waking its threads than on the sums).
        logs_CS = np.stack(atom_logs)
        weights = np.array(plain_weight)
        log_w = np.log(np.maximum(weights, 1e-300))
        best_log_S = np.full(SAMPLES, -np.inf)
        by_size: dict[int, list[int]] = {}
        for r, cols in enumerate(plain_cols):
            if weights[r] > 0.0:  # a weight of 0 never fires
                by_size.setdefault(len(cols), []).append(r)
        for n, rules in by_size.items():
            cols_RN = np.array([plain_cols[r] for r in rules], dtype=np.intp)
            log_w_R = log_w[rules]
            for lo in range(0, len(rules), _BLOCK):
                total_RS = logs_CS[cols_RN[lo : lo + _BLOCK, 0]]
                for k in range(1, n):
                    total_RS += logs_CS[cols_RN[lo : lo + _BLOCK, k]]
                total_RS += log_w_R[lo : lo + _BLOCK, None]
                total_RS /= n
                np.maximum(best_log_S, total_RS.max(axis=0), out=best_log_S)
        best_S = np.maximum(best_S, np.exp(best_log_S))
    return [float(v) for v in best_S]


_BLOCK = 512
"""Rules summed at a time by `_best_numpy` (a block of sums stays in the CPU's cache)."""


def _plain_atoms(a: Antecedent) -> list[Is] | None:
    if isinstance(a, Is):
        return [a]
    if isinstance(a, And) and all(isinstance(o, Is) for o in a.operands):
        return list(a.operands)  # type: ignore[arg-type]
    return None


def _atom_list(a: Antecedent) -> list[Is]:
    if isinstance(a, Is):
        return [a]
    if isinstance(a, Not):
        return _atom_list(a.operand)
    return [x for o in a.operands for x in _atom_list(o)]


def _evaluate(np: Any, a: Antecedent, mu: dict, or_max: bool) -> Any:
    if isinstance(a, Is):
        return _hedged(np, mu[(a.input.text, a.set.text)], a)
    if isinstance(a, Not):
        return 1.0 - _evaluate(np, a.operand, mu, or_max)
    values = [_evaluate(np, o, mu, or_max) for o in a.operands]
    result = values[0]
    for v in values[1:]:
        if isinstance(a, And):
            result = result * v
        elif or_max:
            result = np.maximum(result, v)
        else:
            result = result + v - result * v
    return result
