"""`--new-inputs`: inputs over observation values the file never reads.

Where the file's vocabulary cannot express what the agent does, the missing words are
usually observation values no input reads (CartPole's pole angle in a file about the
pole's spin). Each unread index becomes a candidate input `obs_<i>` with three sets,
`low`, `middle` and `high`, peaking at the 10th, 50th and 90th percentiles of the states
gathered (or five, `very_low` … `very_high`, at the 5th … 95th); a strong partition:
the memberships add up to 1 everywhere. The
candidates are ranked by how much their percentile bins say about the agent's action
(mutual information), and the best few are offered to the rule induction; the ones no
chosen rule reads are dropped again.
"""

from __future__ import annotations

import math

import numpy as np

from kfdqn.dsl import ast

LAYOUTS: dict[int, tuple[tuple[str, ...], tuple[float, ...]]] = {
    3: (("low", "middle", "high"), (0.10, 0.50, 0.90)),
    5: (("very_low", "low", "middle", "high", "very_high"), (0.05, 0.25, 0.50, 0.75, 0.95)),
}
"""Set names and the percentiles of their peaks, per number of sets."""


def read_indices(tree: ast.KnowledgeFile, obs_dim: int) -> set[int]:
    """The observation indices some input of `tree` reads."""
    from kfdqn.fuzzy.spec import lower_knowledge

    spec = lower_knowledge(tree)
    read: set[int] = set()
    for feature, name in zip(spec.features, spec.input_names, strict=True):
        read.update(feature.columns(obs_dim, name))
    return read


def _number(value: float) -> ast.Number:
    text = f"{value:.4g}"
    return ast.Number(float(text), text)


def _round_out(value: float, up: bool) -> float:
    """`value` to 3 significant digits, rounded away from the data (a universe bound)."""
    if value == 0.0:
        return 0.0
    scale = 10.0 ** (math.floor(math.log10(abs(value))) - 2)
    return (math.ceil(value / scale) if up else math.floor(value / scale)) * scale


def _mf(kind: ast.MembershipKind, values: list[float]) -> ast.MembershipFn:
    return ast.MembershipFn(kind, tuple(ast.Param(_number(v)) for v in values))


def _mutual_information(bins: np.ndarray, labels: np.ndarray) -> float:
    joint = np.zeros((int(bins.max()) + 1, int(labels.max()) + 1))
    np.add.at(joint, (bins, labels), 1.0)
    joint /= joint.sum()
    outer = joint.sum(axis=1, keepdims=True) * joint.sum(axis=0, keepdims=True)
    mask = joint > 0
    return float((joint[mask] * np.log(joint[mask] / outer[mask])).sum())


def suggest_inputs(tree: ast.KnowledgeFile, states: np.ndarray, labels: np.ndarray,
                   limit: int, n_sets: int = 3) -> list[ast.Input]:
    """Up to `limit` new inputs over the indices `tree` does not read, best first (by
    the mutual information of their percentile bins with `labels`). An index whose
    percentiles do not separate (a constant, or nearly) is skipped."""
    obs_dim = states.shape[1]
    taken = {i.name.text for i in tree.inputs}
    scored: list[tuple[float, int, ast.Input]] = []
    for index in sorted(set(range(obs_dim)) - read_indices(tree, obs_dim)):
        column = states[:, index].astype(np.float64)
        names, levels = LAYOUTS[n_sets]
        peaks = [float(_number(q).value) for q in np.quantile(column, levels)]
        lo = _round_out(float(column.min()), up=False)
        hi = _round_out(float(column.max()), up=True)
        points = [lo, *peaks, hi]
        if lo == hi or any(b <= a for a, b in zip(peaks, peaks[1:], strict=False)) \
                or not lo <= peaks[0] or not peaks[-1] <= hi:
            continue
        bins = np.searchsorted(np.array(peaks), column)
        score = _mutual_information(bins, labels)
        name = f"obs_{index}"
        while name in taken:
            name += "_suggested"
        percentiles = ", ".join(f"{100 * q:g}" for q in levels)
        comment = (f"# suggested by kfdqn distill: obs[{index}] is read by no input of the "
                   f"file; sets peak at the {percentiles} percentiles of {len(column):,} "
                   "states")
        # A strong partition: shoulders at both ends, triangles between neighbours' peaks.
        sets = [ast.SetDef(ast.Name(names[0]),
                           _mf("trapezoid", [lo, lo, points[1], points[2]]))]
        for k in range(2, n_sets):
            sets.append(ast.SetDef(ast.Name(names[k - 1]),
                                   _mf("triangle", [points[k - 1], points[k], points[k + 1]])))
        sets.append(ast.SetDef(ast.Name(names[-1]),
                               _mf("trapezoid", [points[-3], points[-2], hi, hi])))
        item = ast.Input(ast.Name(name), ast.ObsIndex(index), _number(lo), _number(hi),
                         tuple(sets), comments=(comment,))
        scored.append((-score, index, item))
    scored.sort(key=lambda entry: (entry[0], entry[1]))
    return [item for _, _, item in scored[:limit]]
