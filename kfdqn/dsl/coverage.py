"""Numeric checks on an error-free tree: does each input's universe have a set that
covers it, and is there a region of the input box where no rule fires strongly?

Both are warnings, both are deterministic (a fixed grid per input, and a fixed-seed
sample of the box), and neither uses torch. KFR207 is worked out in plain Python for a
small file; for a large one, first a witness is looked for at each sample point (a
rule that clearly fires there, `_all_covered`), and only when some point has none
does numpy compute the exact figures (`_best_numpy`) the message is made of.

- KFR206: on a grid of `GRID` points across an input's universe, the largest membership
  of its sets drops below `COVER_THRESHOLD`.
- KFR207: on `SAMPLES` points drawn uniformly from the box of all universes, the
  strongest rule's firing, taken per condition (the n-th root of a rule with n
  conditions, so long rules are not penalised for being long), stays below
  `FIRE_THRESHOLD` at some point.
"""

from __future__ import annotations

import itertools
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
    return _scalar(mf.kind, p, x)


def _scalar(kind: str, p: dict[str, float], x: float) -> float:
    """μ(x) of a set of `kind` with the bound parameters `p` (`membership_scalar`, for a
    caller that evaluates one set at many points and binds its parameters once)."""
    if kind == "gaussian":
        z = (x - p["center"]) / p["sigma"]
        return math.exp(-0.5 * z * z)
    if kind == "sigmoid":
        z = min(60.0, max(-60.0, -p["slope"] * (x - p["center"])))
        return 1.0 / (1.0 + math.exp(z))
    if kind == "triangle":
        a, b, c, d = p["a"], p["b"], p["b"], p["c"]
    else:
        a, b, c, d = p["a"], p["b"], p["c"], p["d"]
    up = 1.0 if a == b else min(1.0, max(0.0, (x - a) / (b - a)))
    down = 1.0 if c == d else min(1.0, max(0.0, (d - x) / (d - c)))
    return min(up, down)


def _bound(mf: MembershipFn) -> dict[str, float]:
    p = bind_params(mf)
    assert p is not None, "the coverage checks need checked sets"
    return p


def _hedged_scalar(mu: float, atom: Is) -> float:
    return _hedge(mu, atom.hedges, atom.negated)


def _hedge(mu: float, hedges: tuple[str, ...], negated: bool) -> float:
    for hedge in reversed(hedges):
        mu = mu * mu if hedge == "very" else math.sqrt(mu)
    return 1.0 - mu if negated else mu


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
        shapes = [(s.mf.kind, _bound(s.mf)) for s in inp.sets]
        top = [max(_scalar(kind, p, x) for kind, p in shapes) for x in xs]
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
    plain_atoms: set[tuple] = set()  # the keys of the conditions of the plain conjunctions
    plain: list[tuple[frozenset, float]] = []  # those on distinct conditions, and weights
    work = 0
    for (key, weight), (antecedent, _) in conditions.items():
        if type(antecedent) is Is:
            atoms, n = frozenset((key,)), 1
        elif type(antecedent) is And and all(a[0] == "is" for a in key[1]):  # type: ignore[index]
            atoms, n = key[1], len(antecedent.operands)  # type: ignore[index]
        else:
            found = _atom_list(antecedent)
            named.update(a.input.text for a in found)
            work += SAMPLES * len(found)
            continue
        work += SAMPLES * n
        plain_atoms.update(atoms)
        if len(atoms) == n:
            plain.append((atoms, weight))
    named.update(a[1] for a in plain_atoms)
    used = [i for i in tree.inputs if i.name.text in named]
    if not used:
        return []
    points = sample_points(used)
    if work <= PYTHON_BUDGET:
        best = _best_python(tree, used, points, list(conditions.values()), or_max)
    elif _all_covered(used, points, plain, plain_atoms):
        return []  # no sample is weak: numpy's exact figures would give no message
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


CLEAR_MARGIN = 1e-9
"""How far (relatively) above FIRE_THRESHOLD a firing computed in plain Python must be
for `_all_covered` to count its sample as covered: far more than the last-bit
differences between Python's and numpy's exp and log, so that numpy's exact figures
(`_best_numpy`) would find that sample covered too."""

STRONGEST = 3
"""How many of each input's strongest conditions `_all_covered` combines."""

TRIES = STRONGEST**4
"""Combinations of strong conditions `_all_covered` looks up per sample and inputs."""


def _all_covered(
    used: list[Input],
    points: list[list[float]],
    plain: list[tuple[frozenset, float]],
    atoms: set[tuple],
) -> bool:
    """Whether at every sample point some plain conjunction fires clearly above
    FIRE_THRESHOLD: then no region is dead, whatever the exact figures, and numpy is
    not needed. `plain`: the plain conjunctions on distinct conditions (each as the set
    of its conditions' keys, `semantics.condition_key`) with their weights; `atoms`: the
    conditions of all plain conjunctions. A witness is looked for per sample among the
    combinations of each input's STRONGEST strongest conditions (strongest first) that are
    the conditions of some rule; False as soon as a sample has none (then `_best_numpy`
    computes the exact figures)."""
    # the conjunctions on distinct inputs, by the inputs they read
    tables: dict[frozenset[str], dict[frozenset, float]] = {}
    for conjunction, weight in plain:
        if weight <= 0.0:  # never fires
            continue
        inputs = frozenset([a[1] for a in conjunction])
        if len(inputs) != len(conjunction):
            continue
        table = tables.get(inputs)
        if table is None:
            table = tables[inputs] = {}
        if table.get(conjunction, 0.0) < weight:
            table[conjunction] = weight
    if not tables:
        return False
    # log μ of each condition at each sample (the hedged membership, as `_best_numpy`)
    column = {inp.name.text: k for k, inp in enumerate(used)}
    shapes = {(inp.name.text, s.name.text): (s.mf.kind, _bound(s.mf)) for inp in used
              for s in inp.sets}  # fmt: skip
    logs: dict[tuple, list[float]] = {}
    for a in atoms:
        _, name, set_name, hedges, negated = a
        kind, bound = shapes[(name, set_name)]
        k = column[name]
        logs[a] = [math.log(max(_hedge(_scalar(kind, bound, p[k]), hedges, negated), 1e-300))
                   for p in points]  # fmt: skip
    clear = math.log(FIRE_THRESHOLD * (1.0 + CLEAR_MARGIN))
    # per group of conjunctions, the conditions they use on each input, in a fixed order
    # (so that the witnesses tried do not vary from run to run)
    groups = []
    for table in tables.values():
        on: dict[str, set[tuple]] = {}
        for conjunction in table:
            for a in conjunction:
                on.setdefault(a[1], set()).add(a)
        groups.append((table, [sorted(on[name]) for name in sorted(on)]))
    for s in range(SAMPLES):
        covered = False
        for table, candidates in groups:
            strongest = [sorted(on, key=lambda a: logs[a][s], reverse=True)[:STRONGEST]
                         for on in candidates]  # fmt: skip
            for combination in itertools.islice(itertools.product(*strongest), TRIES):
                weight = table.get(frozenset(combination))
                if weight is None:
                    continue
                total = sum(logs[a][s] for a in combination) + math.log(weight)
                if total / len(combination) >= clear:
                    covered = True
                    break
            if covered:
                break
        if not covered:
            return False
    return True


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
            kind, bound = s.mf.kind, _bound(s.mf)
            mu[(inp.name.text, s.name.text)] = [_scalar(kind, bound, p[k]) for p in points]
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
