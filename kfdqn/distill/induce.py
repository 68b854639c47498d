"""Rule induction over membership degrees: greedy forward selection.

A candidate rule is a conjunction of up to `max_length` conditions `INPUT IS SET` on
different inputs, and one action it favours (the action's highest output term, every
other action its default, as a hand-written `THEN a IS large` gives). The rules act as
the compiled module does: the action is argmax_a Σ_k f_k θ[a, k] (the normaliser
Σ_k f_k is common to all actions), with f_k the product of the memberships. Starting
from the file's own rules, each step adds the candidate that raises the share of
states where the rules' action equals the agent's (the fidelity) the most; it stops
after `max_rules` rules or when no candidate adds `min_gain`. A condition the user's
rules already use is not proposed again (it would be a conflicting or duplicate rule).

Suggested sets (`--new-inputs`) must all be read by some rule or their input is
dropped: once a rule reads a suggested input, the selection keeps enough of its budget
to give each of that input's other sets a rule too (lint warns about unused sets).
Everything is deterministic: ties go to the earlier candidate.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

Condition = tuple[str, str]
"""(input name, set name)."""


@dataclass(frozen=True)
class Favour:
    """How a new rule favours one action: `THEN action IS term`."""

    action_index: int
    action: str
    term: str
    theta_A: np.ndarray
    """The rule's θ column (`term`'s value for the action, every other its default)
    times its weight."""
    weight: float = 1.0
    """`WITH weight` (1: none written)."""


@dataclass
class Chosen:
    conditions: tuple[Condition, ...]
    favour: Favour
    support: float
    """Mean firing strength over the states."""
    agreement: float
    """Firing-weighted share of the states where the agent takes the rule's action."""
    gain: float
    """Fidelity on the training states the rule added when it was chosen."""


@dataclass
class Selection:
    chosen: list[Chosen]
    fidelity_before: float
    fidelity_after: float
    """On the selection's own states, after the whole greedy sequence."""
    check_fidelity: float | None = None
    """On the states `prune` cut the sequence by, after the kept prefix."""
    cut: int = 0
    """Rules `prune` cut off the end of the greedy sequence."""


def candidate_conditions(set_keys: list[Condition], max_length: int,
                         exclude: set[frozenset[Condition]]) -> list[tuple[int, ...]]:
    """Column tuples of every conjunction of 1..max_length sets on distinct inputs."""
    inputs: dict[str, list[int]] = {}
    for column, (input_name, _) in enumerate(set_keys):
        inputs.setdefault(input_name, []).append(column)
    names = list(inputs)
    out: list[tuple[int, ...]] = []
    for length in range(1, max_length + 1):
        for group in itertools.combinations(names, length):
            for columns in itertools.product(*(inputs[n] for n in group)):
                if frozenset(set_keys[c] for c in columns) not in exclude:
                    out.append(tuple(columns))
    return out


def firing_of(mu_NS: np.ndarray, candidates: list[tuple[int, ...]]) -> np.ndarray:
    """[N, C] firing strengths (product of memberships) of every candidate."""
    out = np.empty((mu_NS.shape[0], len(candidates)), dtype=np.float64)
    for c, columns in enumerate(candidates):
        out[:, c] = np.prod(mu_NS[:, list(columns)], axis=1)
    return out


def _accuracy(num_NA: np.ndarray, labels_N: np.ndarray) -> float:
    return float((np.argmax(num_NA, axis=1) == labels_N).mean())


def _accuracies(num_NA: np.ndarray, f_NC: np.ndarray, favour: Favour,
                labels_N: np.ndarray) -> np.ndarray:
    """[C]: the share of states where argmax_a (num + f·θ) is the label, per candidate
    column of `f_NC`."""
    a = favour.action_index
    others = np.delete(favour.theta_A, a)
    bump = favour.theta_A[a] - (others[0] if others.size else 0.0)
    if others.size and np.all(others == others[0]) and bump > 0:
        # θ is the default everywhere but on `a`: adding the default to every action
        # ranks nothing differently, so only `a`'s score moves, by f·bump, and `a` wins
        # where f passes a threshold per state (ties go to the lowest index, as
        # torch.argmax does: strictly past it when the best other action comes first).
        rest = np.delete(num_NA, a, axis=1)
        where_rest = np.argmax(rest, axis=1)
        where_rest = where_rest + (where_rest >= a)  # back to action indices
        threshold_N = (rest.max(axis=1) - num_NA[:, a]) / bump
        threshold_N = np.where(where_rest < a, threshold_N, np.nextafter(threshold_N, -np.inf))
        wins_NC = f_NC > threshold_N[:, None]
        right_before = labels_N == where_rest
        gained = (labels_N == a) & ~right_before
        correct = right_before.sum() + np.count_nonzero(wins_NC[gained], axis=0) \
            - np.count_nonzero(wins_NC[right_before], axis=0)
        return correct / len(labels_N)
    trial_NCA = num_NA[:, None, :] + f_NC[:, :, None] * favour.theta_A[None, None, :]
    return (np.argmax(trial_NCA, axis=2) == labels_N[:, None]).mean(axis=0)


def _best_addition(num_NA: np.ndarray, firing_NC: np.ndarray, labels_N: np.ndarray,
                   favours: list[Favour], allowed_C: np.ndarray,
                   agrees_CA: np.ndarray | None = None, chunk: int = 256
                   ) -> tuple[float, int, int] | None:
    """(accuracy, candidate, favour index) of the best single addition, or None. With
    `agrees_CA`, a candidate may favour only an action it agrees with."""
    best: tuple[float, int, int] | None = None
    for fi, favour in enumerate(favours):
        mask_C = allowed_C if agrees_CA is None else allowed_C & agrees_CA[:, favour.action_index]
        columns = np.flatnonzero(mask_C)
        for start in range(0, len(columns), chunk):
            part = columns[start:start + chunk]
            acc_C = _accuracies(num_NA, firing_NC[:, part], favour, labels_N)
            top = int(np.argmax(acc_C))
            if best is None or acc_C[top] > best[0] or (
                    acc_C[top] == best[0] and (int(part[top]), fi) < (best[1], best[2])):
                best = (float(acc_C[top]), int(part[top]), fi)
    return best


def _paying_addition(num_NA: np.ndarray, firing_NC: np.ndarray, labels_N: np.ndarray,
                     favours: list[Favour], wanted: list[int], where: list[np.ndarray],
                     owe_sets: bool, agrees_CA: np.ndarray | None
                     ) -> tuple[float, int, int] | None:
    """The best rule that pays what is owed: a rule over the candidates of `where[0]`
    (those reading an owed set, when sets are owed), favouring an owed action (indices
    `wanted` into `favours`) if one can; without owed sets, any free candidate for an
    owed action."""
    for allowed in where:
        if wanted:
            found = _best_addition(num_NA, firing_NC, labels_N, [favours[i] for i in wanted],
                                   allowed)
            if found is not None:
                return found[0], found[1], wanted[found[2]]
        if owe_sets:
            return (_best_addition(num_NA, firing_NC, labels_N, favours, allowed, agrees_CA)
                    or _best_addition(num_NA, firing_NC, labels_N, favours, allowed))
    return None


def select_rules(mu_NS: np.ndarray, set_keys: list[Condition], labels_N: np.ndarray,
                 base_num_NA: np.ndarray, favours: list[Favour],
                 exclude: set[frozenset[Condition]], required: dict[str, list[str]],
                 max_rules: int, max_length: int, min_gain: float, min_support: float,
                 must_read: frozenset[str] = frozenset(),
                 must_favour: frozenset[int] = frozenset(),
                 min_agreement: float = 0.0) -> Selection:
    """Greedy forward selection (module docstring).

    `required` maps inputs whose every set must be read once one is (the suggested
    inputs) to their set names; the inputs in `must_read` must be read from the start,
    and each action in `must_favour` needs a rule favouring it (a file with no rules of
    its own: lint wants every set used and every action favoured). What these owe is
    paid from the budget, with rules that gain less than `min_gain` if need be.

    A rule may favour only an action the agent takes in at least `min_agreement` of the
    firing-weighted states where it fires (so that each rule reads as true on its own,
    not only as a counterweight to others); a rule that pays for an owed set or action
    keeps to that too where any candidate can."""
    candidates = candidate_conditions(set_keys, max_length, exclude)
    firing_NC = firing_of(mu_NS, candidates)
    support_C = firing_NC.mean(axis=0)
    usable_C = support_C >= min_support
    onehot_NA = np.eye(base_num_NA.shape[1])[labels_N]
    totals_C = firing_NC.sum(axis=0)
    share_CA = (firing_NC.T @ onehot_NA) / np.where(totals_C > 0, totals_C, 1.0)[:, None]
    agrees_CA = share_CA >= min_agreement if min_agreement > 0 else None
    num_NA = base_num_NA.astype(np.float64).copy()
    start_fidelity = current = _accuracy(num_NA, labels_N)
    chosen: list[Chosen] = []
    used: set[Condition] = set()
    favoured: set[int] = set()

    def open_sets(keys: set[Condition]) -> set[Condition]:
        """Required sets of the inputs in play that no rule reads yet."""
        live = {name for name, _ in keys if name in required} | set(must_read)
        return {(name, s) for name in live for s in required.get(name, ())} - keys

    taken = np.zeros(len(candidates), dtype=bool)
    while len(chosen) < max_rules:
        budget = max_rules - len(chosen)
        owed_sets = open_sets(used)
        owed_actions = set(must_favour) - favoured
        debt = len(owed_sets) + len(owed_actions)
        # A rule may open a suggested input only if the budget can still pay its sets.
        fits_C = np.array([len(open_sets(used | {set_keys[c] for c in cols}))
                           + len(owed_actions) <= budget - 1 for cols in candidates],
                          dtype=bool)
        allowed_C = usable_C & ~taken & fits_C
        pays_C = np.array([any(set_keys[c] in owed_sets for c in cols) for cols in candidates],
                          dtype=bool)

        # A file of words only pays first: its rules must read every set and favour every
        # action, and the greedy steps may otherwise use up the conditions that could.
        pay_first = bool(must_read or must_favour) and debt > 0
        where = ([allowed_C & pays_C] if owed_sets else []) + [usable_C & ~taken]
        wanted = [i for i, f in enumerate(favours) if f.action_index in owed_actions]
        if debt and (debt >= budget or pay_first):
            best = _paying_addition(num_NA, firing_NC, labels_N, favours, wanted, where,
                                    bool(owed_sets), agrees_CA)
        else:
            best = _best_addition(num_NA, firing_NC, labels_N, favours, allowed_C, agrees_CA)
        if best is None or best[0] - current < min_gain:
            if not debt:
                break
            # what is left of the budget pays what is owed
            best = _paying_addition(num_NA, firing_NC, labels_N, favours, wanted, where,
                                    bool(owed_sets), agrees_CA)
            if best is None:
                break
        accuracy, c, fi = best
        favour = favours[fi]
        f_N = firing_NC[:, c]
        total = float(f_N.sum())
        agreement = float((f_N * (labels_N == favour.action_index)).sum() / total) if total else 0.0
        conditions = tuple(set_keys[col] for col in candidates[c])
        chosen.append(Chosen(conditions, favour, float(support_C[c]), agreement,
                             accuracy - current))
        used.update(conditions)
        favoured.add(favour.action_index)
        taken[c] = True
        num_NA += f_N[:, None] * favour.theta_A[None, :]
        current = accuracy
    return Selection(chosen, start_fidelity, current)


def owes(chosen: list[Chosen], required: dict[str, list[str]], must_read: frozenset[str],
         must_favour: frozenset[int]) -> bool:
    """Whether the rules `chosen` leave a required set unread or an action unfavoured."""
    used = {c for rule in chosen for c in rule.conditions}
    live = {name for name, _ in used if name in required} | set(must_read)
    if any((name, s) not in used for name in live for s in required.get(name, ())):
        return True
    return bool(set(must_favour) - {rule.favour.action_index for rule in chosen})


def prune(selection: Selection, mu_NS: np.ndarray, set_keys: list[Condition],
          labels_N: np.ndarray, base_num_NA: np.ndarray, required: dict[str, list[str]],
          must_read: frozenset[str], must_favour: frozenset[int]) -> Selection:
    """The shortest prefix of the chosen rules with the best fidelity on other states
    (`mu_NS`, `labels_N`: states the selection never saw), among the prefixes that owe
    nothing; greedy steps that only fit the selection's own states are cut off."""
    column = {key: i for i, key in enumerate(set_keys)}
    num_NA = base_num_NA.astype(np.float64).copy()
    best_k, best = None, -1.0
    for k in range(len(selection.chosen) + 1):
        if k:
            rule = selection.chosen[k - 1]
            f_N = np.prod(mu_NS[:, [column[c] for c in rule.conditions]], axis=1)
            num_NA += f_N[:, None] * rule.favour.theta_A[None, :]
        if owes(selection.chosen[:k], required, must_read, must_favour):
            continue
        fidelity = _accuracy(num_NA, labels_N)
        if fidelity > best:
            best_k, best = k, fidelity
    if best_k is None:  # no prefix pays its way: keep them all
        return selection
    return Selection(selection.chosen[:best_k], selection.fidelity_before,
                     selection.fidelity_after, best, len(selection.chosen) - best_k)
