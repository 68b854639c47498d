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

from typing import Any

from kfdqn.dsl.analysis import bind_params
from kfdqn.dsl.ast import And, Antecedent, Input, Is, KnowledgeFile, MembershipFn, Not
from kfdqn.dsl.diagnostics import Diagnostic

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


def _hedged(np: Any, mu: Any, atom: Is) -> Any:
    for hedge in reversed(atom.hedges):  # innermost-last: `very somewhat x` = very(somewhat(x))
        mu = mu * mu if hedge == "very" else np.sqrt(mu)
    return 1.0 - mu if atom.negated else mu


def check_coverage(tree: KnowledgeFile, filename: str) -> list[Diagnostic]:
    inputs = tree.inputs
    rules = tree.rules
    if not inputs or not rules:
        return []
    import numpy as np

    out: list[Diagnostic] = []
    for inp in inputs:
        if not inp.sets:
            continue
        xs = np.linspace(inp.lo.value, inp.hi.value, GRID)
        top = np.max(np.stack([membership(np, s.mf, xs) for s in inp.sets]), axis=0)
        if float(top.min()) < COVER_THRESHOLD:
            low = xs[top < COVER_THRESHOLD]
            out.append(
                Diagnostic.make(
                    "KFR206",
                    f"no set of input '{inp.name.text}' reaches {COVER_THRESHOLD:g} between "
                    f"{low.min():.4g} and {low.max():.4g} (lowest {top.min():.3g} at "
                    f"{xs[int(top.argmin())]:.4g})",
                    inp.name.span,
                    filename,
                    "widen the neighbouring sets or add one there",
                )
            )
    out += _dead_regions(np, tree, filename)
    return out


def _dead_regions(np: Any, tree: KnowledgeFile, filename: str) -> list[Diagnostic]:
    inputs = {i.name.text: i for i in tree.inputs}
    named: set[str] = set()
    for r in tree.rules:
        named |= _inputs_of(r.antecedent)
    used = [i for i in tree.inputs if i.name.text in named]
    if not used:
        return []
    rng = np.random.default_rng(SEED)
    lo = np.array([i.lo.value for i in used])
    hi = np.array([i.hi.value for i in used])
    points_SI = lo + (hi - lo) * rng.random((SAMPLES, len(used)))
    column = {i.name.text: k for k, i in enumerate(used)}
    or_max = any(
        o.name.text.lower() == "or" and o.value.text.lower() == "max" for o in tree.options
    )

    # Memberships of every (input, set) at every sample, computed once.
    mu: dict[tuple[str, str], Any] = {}
    for name, k in column.items():
        for s in inputs[name].sets:
            mu[(name, s.name.text)] = membership(np, s.mf, points_SI[:, k])

    # Plain conjunctions (the common case) in log space: one matrix product for all.
    atom_col: dict[tuple, int] = {}
    atom_logs: list[Any] = []
    plain_cols: list[list[int]] = []
    plain_scale: list[float] = []
    other: list[tuple[Antecedent, float]] = []
    seen_plain: set[tuple] = set()
    for rule in tree.rules:
        weight = rule.weight.value if rule.weight is not None else 1.0
        atoms = _plain_atoms(rule.antecedent)
        if atoms is None:
            other.append((rule.antecedent, weight))
            continue
        key = (
            tuple(sorted((a.input.text, a.set.text, a.hedges, a.negated) for a in atoms)),
            weight,
        )
        if key in seen_plain:
            continue
        seen_plain.add(key)
        cols = []
        for a in atoms:
            akey = (a.input.text, a.set.text, a.hedges, a.negated)
            if akey not in atom_col:
                atom_col[akey] = len(atom_logs)
                atom_logs.append(
                    np.log(np.maximum(_hedged(np, mu[(a.input.text, a.set.text)], a), 1e-300))
                )
            cols.append(atom_col[akey])
        plain_cols.append(cols)
        plain_scale.append(weight)

    best_S = np.zeros(SAMPLES)
    if plain_cols:
        logs_SC = np.stack(atom_logs, axis=1)
        weights_CR = np.zeros((len(atom_logs), len(plain_cols)))
        n_R = np.zeros(len(plain_cols))
        for r, cols in enumerate(plain_cols):
            for c in cols:
                weights_CR[c, r] += 1.0
            n_R[r] = len(cols)
        log_w_R = np.log(np.maximum(np.array(plain_scale), 1e-300))
        strength_SR = (logs_SC @ weights_CR + log_w_R) / n_R
        best_S = np.exp(strength_SR.max(axis=1))
    for antecedent, weight in other:
        firing = _evaluate(np, antecedent, mu, or_max) * weight
        n = len(_atom_list(antecedent))
        best_S = np.maximum(best_S, np.maximum(firing, 0.0) ** (1.0 / n))

    weak = best_S < FIRE_THRESHOLD
    if not weak.any():
        return []
    worst = int(best_S.argmin())
    where = ", ".join(f"{i.name.text}={points_SI[worst, k]:.4g}" for k, i in enumerate(used))
    share = float(weak.mean())
    return [
        Diagnostic.make(
            "KFR207",
            f"in {share:.0%} of the input box no rule fires strongly (per-condition "
            f"strength below {FIRE_THRESHOLD:g}); weakest near {where}",
            tree.rules[0].span,
            filename,
            "add a rule for that region, or widen the sets it lies between",
        )
    ]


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


def _inputs_of(a: Antecedent) -> set[str]:
    return {atom.input.text for atom in _atom_list(a)}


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


def universe_of(inp: Input) -> tuple[float, float]:
    return inp.lo.value, inp.hi.value
