"""`distill(run_dir, settings)`: the whole of `kfdqn distill` but the writing.

1. Load the run's greedy policy (`kfdqn.api.load`) and the vocabulary: the run's own
   rules, or a `--vocabulary` file checked against the run's env.
2. Gather states: the checkpoint's replay buffer and greedy roll-outs of the agent;
   label each with the agent's greedy action. The run's rules keep the consequents
   that agree more with those labels: as the exporter writes them
   (`kfdqn.export.export_text`) or as written (`keep_consequents`).
3. With `--new-inputs`, add inputs over unread observation values (`suggest`).
4. Induce rules (`induce.select_rules`); then `dagger_rounds` times roll the distilled
   rules out, label the states they reach with the agent's action, and induce again
   (the rules must act well where they themselves lead, not only where the agent does).
5. Flag the user's rules the agent contradicts; render the text (`render`); check it
   lints without errors and reads back to the rules chosen.
6. Measure on held-out seeds: fidelity, and the greedy returns of the distilled rules
   alone, the agent, the rules as written and (KFDQN) as exported.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from kfdqn.distill.induce import Chosen, Favour, prune, select_rules
from kfdqn.distill.render import FLAG_PREFIX, Flag, render
from kfdqn.distill.states import buffer_states, rollouts, seed_base
from kfdqn.distill.suggest import suggest_inputs
from kfdqn.dsl import ast
from kfdqn.errors import DiagnosticsError, KfdqnError, UsageError

NO_RULES_CODE = "KFR120"
"""Lint's error for a file without rules, which a vocabulary may be."""
UNFAVOURED_CODE = "KFR208"
"""Lint's warning for an action no rule favours."""


@dataclass
class DistillSettings:
    max_rules: int = 16
    """The most new rules added."""
    states: int = 20_000
    """States gathered before the DAgger rounds (`buffer_share` at most from the replay
    buffer, the rest from the agent's greedy roll-outs)."""
    max_length: int = 2
    """The most conditions in a new rule."""
    new_inputs: bool = False
    max_new_inputs: int = 3
    min_gain: float = 0.001
    """A rule must raise the training fidelity by this share to be added."""
    min_support: float = 0.005
    min_agreement: float = 0.5
    """A new rule favours only an action the agent takes in this share of the states
    where the rule fires (firing-weighted)."""
    gather_episodes: int = 30
    dagger_rounds: int = 2
    dagger_episodes: int = 5
    check_episodes: int = 10
    """Agent roll-outs whose states decide where the greedy sequence is cut (0: never)."""
    heldout_episodes: int = 10
    episodes: int = 10
    """Greedy roll-outs per policy for the returns."""
    seed: int = 0
    weights: tuple[float, ...] = (1.0,)
    """The rule weights a new rule may take (`WITH w`)."""
    new_input_sets: int = 5
    """Sets per suggested input (3 or 5)."""
    buffer_share: float = 0.25
    """The most of `states` drawn from the replay buffer."""
    vocabulary: Path | None = None
    allow_import: bool = False
    consequents: str = "auto"
    """The run's rules keep their consequents "exported", "written", or ("auto") the
    ones that choose the agent's action in more of the gathered states."""


CONSEQUENTS = ("auto", "exported", "written")


@dataclass
class DistillResult:
    text: str
    """The distilled file."""
    user_file: Path | None
    """The user's file: the run's recorded source, or the --vocabulary file."""
    report: dict[str, Any]
    notes: list[str] = field(default_factory=list)


@dataclass
class _Vocabulary:
    text: str
    """The text new rules are added to (BOM and line ends kept)."""
    tree: ast.KnowledgeFile
    written: ast.KnowledgeFile
    """The rules as the user wrote them (the run's rules.kfr, or the vocabulary)."""
    name: str
    user_file: Path | None
    written_text: str
    """The user's text as written (BOM and line ends kept)."""
    exported: ast.KnowledgeFile | None
    """The run's rules with the consequents the exporter writes; None for a vocabulary."""


def _env_spaces(env_id: str):
    from kfdqn.dsl.binding import spaces_of
    from kfdqn.envs.lookup import make_env

    env = make_env(env_id)
    try:
        return spaces_of(env, label=f"env '{env_id}'")
    finally:
        env.close()


def _vocabulary(run_dir: Path, algo: str, env_id: str, path: Path | None) -> _Vocabulary:
    from kfdqn.dsl import check_spaces_of, check_text, loads, raise_on_errors
    from kfdqn.dsl.source import strip_bom
    from kfdqn.export import export_text
    from kfdqn.rundir.knowledge import load_run_knowledge, read_text_exact

    if path is not None:
        raw = read_text_exact(Path(path))
        text, tree, diagnostics = check_text(path)
        # A vocabulary may be words only: its rules are what distill writes.
        tree = raise_on_errors(path, text, tree, [d for d in diagnostics
                                                  if d.code != NO_RULES_CODE])
        named = tree.header.env.text if tree.header and tree.header.env else None
        if named is not None and named != env_id:
            raise UsageError(f"{path} is a vocabulary for {named}, but {run_dir} trained on "
                             f"{env_id}", hint=f"pass a rule file for {env_id}")
        assert text is not None  # a tree implies the text decoded
        raise_on_errors(path, text, tree,
                        check_spaces_of(tree, text, str(path), _env_spaces(env_id)))
        return _Vocabulary(raw, tree, tree, str(path), Path(path), raw, None)
    if algo != "kfdqn":
        raise UsageError(f"{run_dir} trained {algo}, without rules: there is no vocabulary "
                         "to distil into",
                         hint="pass --vocabulary FILE.kfr (its inputs, sets and actions; its "
                              "rules may be empty)")
    run = load_run_knowledge(run_dir)
    exported = export_text(run.rules_text, run.knowledge, str(run.rules_path))
    written = loads(strip_bom(run.rules_text), str(run.rules_path))
    return _Vocabulary(exported.text, exported.tree, written, str(run.rules_path),
                       run.source_path, run.rules_text, exported.tree)


def keep_consequents(vocab: _Vocabulary, mode: str, exported, written, states: np.ndarray,
                     labels: np.ndarray) -> tuple[_Vocabulary, dict[str, Any]]:
    """The vocabulary whose rules keep the consequents `mode` names, and the share of
    `states` where each version's rules (`exported` and `written`, compiled; `exported`
    None for a vocabulary file) choose the agent's action (`labels`). "auto" keeps the
    written ones only where they agree more: a trained KFDQN may deploy its rules as
    written (docs/algorithm.md, "Deployment"), and then the learned consequents describe
    nothing the agent does."""
    if exported is None:
        return vocab, {"kept": "vocabulary"}
    agreement = {how: float((_rules_action(module, states) == labels).mean())
                 for how, module in (("exported", exported), ("written", written))}
    kept = mode if mode != "auto" else (
        "written" if agreement["written"] > agreement["exported"] else "exported")
    record = {"kept": kept, "agreement": agreement}
    if kept == "exported":
        return vocab, record
    return replace(vocab, text=vocab.written_text, tree=vocab.written), record


def _with_items(tree: ast.KnowledgeFile, items: list[ast.Item]) -> ast.KnowledgeFile:
    return ast.KnowledgeFile(tuple(tree.items) + tuple(items))


def _favours(tree: ast.KnowledgeFile, n_actions: int,
             weights: tuple[float, ...] = (1.0,)) -> list[Favour]:
    """For each declared action and weight, `THEN action IS term [WITH weight]` with the
    action's highest term."""
    from kfdqn.dsl.semantics import initial_theta, terms_of

    frame = [i for i in tree.items if isinstance(i, ast.Action | ast.OutputBlock)]
    out: list[Favour] = []
    for action in sorted(tree.actions, key=lambda a: a.index):
        terms = terms_of(tree, action)
        if not terms or not 0 <= action.index < n_actions:
            continue
        term = max(terms, key=lambda t: (terms[t], t))
        rule = ast.Rule(ast.Is(ast.Name("x"), ast.Name("s")),
                        (ast.Consequent(action.name, ast.Name(term)),))
        column = np.array([row[0] for row in initial_theta(
            ast.KnowledgeFile((*frame, rule)), n_actions)], dtype=np.float64)
        if int(np.argmax(column)) == action.index and column.max() > np.delete(
                column, action.index).max(initial=-np.inf):
            out += [Favour(action.index, action.name.text, term, w * column, w)
                    for w in weights]
    return out


def _plain_conditions(antecedent: ast.Antecedent) -> frozenset[tuple[str, str]] | None:
    """The (input, set) pairs of an AND of plain `IS` conditions, else None."""
    parts = antecedent.operands if isinstance(antecedent, ast.And) else (antecedent,)
    if all(isinstance(p, ast.Is) and not p.hedges and not p.negated for p in parts):
        return frozenset((p.input.text, p.set.text) for p in parts)  # type: ignore[union-attr]
    return None


def _rule_of(chosen: Chosen, name: str) -> ast.Rule:
    conditions = tuple(ast.Is(ast.Name(i), ast.Name(s)) for i, s in chosen.conditions)
    antecedent = conditions[0] if len(conditions) == 1 else ast.And(conditions)
    comment = (f"# support {chosen.support:.3f}, agreement {chosen.agreement:.2f}, "
               f"fidelity {100 * chosen.gain:+.1f} pts")
    weight = chosen.favour.weight
    return ast.Rule(antecedent, (ast.Consequent(ast.Name(chosen.favour.action),
                                                ast.Name(chosen.favour.term)),),
                    name=ast.Name(name), trailing_comment=comment,
                    weight=None if weight == 1.0 else ast.Number(weight, f"{weight:g}"))


def _compile(tree: ast.KnowledgeFile, n_actions: int, obs_dim: int):
    """The compiled module of `tree`. A file of words only (no rules) gets one rule of
    weight 0, which never fires: every score stays 0, as with no rules at all, and the
    module still computes memberships."""
    from kfdqn.fuzzy import compile_knowledge

    if not tree.rules:
        item, action = tree.inputs[0], tree.actions[0]
        term = tree.output.terms[0] if tree.output else action.terms.terms[0]  # type: ignore
        silent = ast.Rule(ast.Is(item.name, item.sets[0].name),
                          (ast.Consequent(action.name, term.name),), weight=ast.Number(0.0))
        tree = _with_items(tree, [silent])
    return compile_knowledge(tree, n_actions=n_actions, obs_dim=obs_dim)


def _rules_action(module, states: np.ndarray) -> np.ndarray:
    import torch

    with torch.no_grad():
        return module.greedy_action(torch.from_numpy(states)).numpy()


def _rules_chooser(module):
    """The rules' greedy actions for a batch of observations (`greedy_action`, ties to
    the lowest index)."""
    def choose(obs_BD: np.ndarray) -> np.ndarray:
        return _rules_action(module, obs_BD)
    return choose


def _agent_chooser(policy):
    """The agent's greedy actions for a batch (`Policy.predict`: the agent's own rule,
    as `kfdqn eval` acts)."""
    return lambda obs_BD: np.asarray(policy.predict(obs_BD), dtype=np.int64)


def _numerator(module, states: np.ndarray) -> np.ndarray:
    """Σ_k f_k θ[a, k] of a compiled file's rules, [N, A] float64."""
    import torch

    with torch.no_grad():
        firing = module.firing(torch.from_numpy(states)).double().numpy()
        theta = module.theta.detach().double().numpy()
    return firing @ theta.T


def _stats(values: list[float]) -> dict[str, float]:
    return {"mean": float(np.mean(values)), "median": float(np.median(values)),
            "min": float(np.min(values)), "max": float(np.max(values))}


def _thin(states: np.ndarray, limit: int, rng: np.random.Generator) -> np.ndarray:
    if len(states) <= limit:
        return states
    return states[np.sort(rng.choice(len(states), size=limit, replace=False))]


def _contradictions(vocab: _Vocabulary, base, exported, states: np.ndarray,
                    labels: np.ndarray, min_support: float
                    ) -> tuple[list[Flag], list[dict[str, Any]]]:
    """The user's rules the agent contradicts: over the states where a rule fires
    (weighted by its firing), the agent takes the action the rule prefers in less than
    half of them, for the rule as written or as exported. The comment for each, and its
    record for the report. `exported`: the compiled export, or None."""
    import torch

    from kfdqn.dsl.semantics import initial_theta

    n_actions = int(base.theta.shape[0])
    with torch.no_grad():
        firing = base.firing(torch.from_numpy(states)).double().numpy()
    versions = [("as written", np.array(initial_theta(vocab.written, n_actions),
                                        dtype=np.float64))]
    if exported is not None:
        versions.append(("as exported", exported.theta.detach().double().numpy()))
    flags: list[Flag] = []
    flagged: list[dict[str, Any]] = []
    action_names = list(base.action_names)
    for k, rule in enumerate(vocab.tree.rules):
        f = firing[:, k]
        total = float(f.sum())
        support = float(f.mean())
        if total <= 0 or support < min_support:
            continue
        shares = np.array([(f * (labels == a)).sum() / total for a in range(n_actions)])
        said = []
        for how, theta in versions:
            column = theta[:, k] if theta.shape[1] > k else None
            if column is None or np.count_nonzero(column == column.max()) != 1:
                continue  # a rule that prefers no single action cannot be contradicted
            preferred = int(np.argmax(column))
            if shares[preferred] < 0.5:
                said.append((how, preferred))
        if not said:
            continue
        agent_action = int(np.argmax(shares))
        hows = " and ".join(how for how, _ in said)
        prefers = ", ".join(sorted({action_names[p] for _, p in said}))
        comment = (f"{FLAG_PREFIX} the agent contradicts this rule ({hows}): where it fires "
                   f"(support {support:.3f}) the agent takes {action_names[agent_action]} in "
                   f"{100 * shares[agent_action]:.0f} % of the states, the rule prefers "
                   f"{prefers}")
        flags.append(Flag(rule, comment))
        flagged.append({"rule": ast.rule_label(rule, k), "support": support,
                        "agent_action": action_names[agent_action],
                        "agent_share": float(shares[agent_action]),
                        "contradicted": [how for how, _ in said]})
    return flags, flagged


def distill(run_dir: Path, settings: DistillSettings) -> DistillResult:
    import torch

    from kfdqn.api import load
    from kfdqn.dsl import parse
    from kfdqn.dsl.diagnostics import has_errors, summary
    from kfdqn.dsl.source import strip_bom

    started, started_cpu = time.perf_counter(), time.process_time()
    if settings.max_rules < 1 or settings.states < 100 or settings.max_length < 1:
        raise UsageError("--max-rules must be >= 1, --states >= 100, --max-length >= 1")
    if settings.consequents not in CONSEQUENTS:
        raise UsageError(f"--consequents {settings.consequents!r}: not a choice",
                         hint="one of " + ", ".join(CONSEQUENTS))
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir}: no such run directory",
                         hint="pass the --out directory of a `kfdqn train` run")
    torch.set_num_threads(1)
    policy = load(run_dir, allow_import=settings.allow_import)
    env_id, obs_dim, n_actions = policy.env_id, policy.obs_dim, policy.n_actions
    max_steps = policy.config.max_episode_steps or None
    vocab = _vocabulary(run_dir, policy.algo, env_id, settings.vocabulary)
    if not vocab.tree.inputs or not vocab.tree.actions:
        missing = "input" if not vocab.tree.inputs else "action"
        raise UsageError(f"{vocab.name} declares no {missing}",
                         hint="a vocabulary needs the inputs, sets and actions rules are made of")
    favours = _favours(vocab.tree, n_actions, settings.weights)
    if not favours:
        raise UsageError(f"{vocab.name} declares no action a rule can favour",
                         hint="declare the env's actions and an output term above the default")

    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, 2020]))

    agent = label = _agent_chooser(policy)  # one batch of observations -> actions

    buffered = buffer_states(run_dir, int(settings.states * settings.buffer_share), rng)
    gathered = rollouts(env_id, agent, settings.gather_episodes,
                        seed_base("gather", settings.seed), max_steps).states
    parts = [s for s in (buffered, _thin(gathered, settings.states - len(buffered), rng))
             if len(s)]
    states = np.concatenate(parts).astype(np.float32)
    labels = label(states)
    # Each version of the user's rules compiled once: the base of the induction is one
    # of them, the other is played for the report.
    exported = (None if vocab.exported is None
                else _compile(vocab.exported, n_actions, obs_dim))
    written_module = _compile(vocab.written, n_actions, obs_dim)
    vocab, consequents = keep_consequents(vocab, settings.consequents, exported,
                                          written_module, states, labels)
    base = exported if consequents["kept"] == "exported" else written_module
    # Again for the version kept: the export may declare an action the file did not.
    favours = _favours(vocab.tree, n_actions, settings.weights)

    suggested: list[ast.Input] = []
    if settings.new_inputs:
        suggested = suggest_inputs(vocab.tree, states, labels, settings.max_new_inputs,
                                   settings.new_input_sets)
    words = _compile(_with_items(vocab.tree, list(suggested)), n_actions, obs_dim)
    set_keys = list(words.set_names)
    exclude = {c for c in (_plain_conditions(r.antecedent) for r in vocab.tree.rules) if c}
    required = {i.name.text: [s.name.text for s in i.sets] for i in suggested}
    must_read: frozenset[str] = frozenset()
    must_favour: frozenset[int] = frozenset()
    if not vocab.tree.rules:  # words only: every set read, every action favoured
        required.update({i.name.text: [s.name.text for s in i.sets] for i in vocab.tree.inputs})
        must_read = frozenset(i.name.text for i in vocab.tree.inputs)
        must_favour = frozenset(f.action_index for f in favours)

    def memberships(batch: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return words.memberships(torch.from_numpy(batch)).double().numpy()

    # Agent roll-outs of their own, to cut the greedy sequence where it stops helping.
    check = rollouts(env_id, agent, settings.check_episodes, seed_base("check", settings.seed),
                     max_steps).states
    check_labels = label(check) if len(check) else np.zeros(0, dtype=np.int64)

    def select(batch: np.ndarray, batch_labels: np.ndarray):
        found = select_rules(memberships(batch), set_keys, batch_labels,
                             _numerator(base, batch), favours, exclude, required,
                             settings.max_rules, settings.max_length, settings.min_gain,
                             settings.min_support, must_read, must_favour,
                             settings.min_agreement)
        if not len(check):
            return found
        return prune(found, memberships(check), set_keys, check_labels,
                     _numerator(base, check), required, must_read, must_favour)

    taken = {r.name.text for r in vocab.tree.rules if r.name is not None}
    names = [n for n in (f"distilled_{i}" for i in range(1, 10 * settings.max_rules + 1))
             if n not in taken][:settings.max_rules]

    def assemble(chosen: list[Chosen]) -> tuple[list[ast.Input], list[ast.Rule]]:
        read = {c for rule in chosen for c in rule.conditions}
        inputs = []
        for item in suggested:
            sets = tuple(s for s in item.sets if (item.name.text, s.name.text) in read)
            if sets:
                inputs.append(ast.Input(item.name, item.expr, item.lo, item.hi, sets,
                                        comments=item.comments))
        return inputs, [_rule_of(c, n) for c, n in zip(chosen, names, strict=False)]

    selection = select(states, labels)
    dagger_states = 0
    for round_ in range(settings.dagger_rounds):
        inputs, rules = assemble(selection.chosen)
        module = _compile(_with_items(vocab.tree, [*inputs, *rules]), n_actions, obs_dim)
        reached = rollouts(env_id, _rules_chooser(module), settings.dagger_episodes,
                           seed_base("dagger", settings.seed)
                           + round_ * settings.dagger_episodes, max_steps).states
        reached = _thin(reached, max(settings.states // 4, 1), rng)
        if len(reached):
            dagger_states += len(reached)
            states = np.concatenate([states, reached])
            labels = np.concatenate([labels, label(reached)])
        selection = select(states, labels)
    inputs, rules = assemble(selection.chosen)

    flags, flagged = _contradictions(vocab, base, exported, states, labels,
                                     settings.min_support)

    heldout = rollouts(env_id, agent, settings.heldout_episodes,
                       seed_base("heldout", settings.seed), max_steps).states
    heldout_labels = label(heldout)
    final_tree = _with_items(vocab.tree, [*inputs, *rules])
    final = _compile(final_tree, n_actions, obs_dim)
    fidelity = float((_rules_action(final, heldout) == heldout_labels).mean())
    fidelity_file = float((_rules_action(base, heldout) == heldout_labels).mean())
    fidelity_written = float((_rules_action(written_module, heldout) == heldout_labels).mean())

    block = [
        f"# Induced by kfdqn distill from {run_dir} ({policy.algo} on {env_id}): "
        f"{len(states):,} states",
        "# labelled with the agent's greedy action. Fidelity (the share of "
        f"{len(heldout):,} held-out states",
        f"# where the rules choose the agent's action): {100 * fidelity_file:.1f} % with "
        f"the rules above alone, {100 * fidelity:.1f} % with these.",
        "# support: mean firing strength over the states; agreement: the firing-weighted "
        "share",
        "# of them where the agent takes the rule's action.",
    ]
    if consequents["kept"] != "vocabulary":
        other = "exported" if consequents["kept"] == "written" else "written"
        kept, agreement = consequents["kept"], consequents["agreement"]
        block += [f"# The rules above keep their consequents as {kept}: they choose the "
                  f"agent's action in {100 * agreement[kept]:.1f} %",
                  f"# of the states, as {other} in {100 * agreement[other]:.1f} %."]
    if not rules:
        block.append("# No rule over this file's inputs and sets raised the fidelity by "
                     f"{100 * settings.min_gain:g} % or more"
                     + ("." if settings.new_inputs else "; --new-inputs may find some."))
    filename = f"distilled from {run_dir}"
    spaces = _env_spaces(env_id)
    text = render(vocab.text, vocab.tree, flags, inputs, block, rules)
    tree, diagnostics = parse(strip_bom(text), filename, spaces)
    # The exporter declares an env action the user's file did not (to hold its learned
    # scores); when no rule favours it, lint's KFR208 is about the export, not a mistake
    # in the rules, and the file says so once.
    declared = {a.name.text for a in vocab.written.actions}
    exported_only = sorted({a.name.text for a in vocab.tree.actions} - declared)
    unfavoured = [d for d in diagnostics if d.code == UNFAVOURED_CODE
                  and any(f"'{name}'" in d.message for name in exported_only)]
    if unfavoured and len(unfavoured) == sum(d.code == UNFAVOURED_CODE for d in diagnostics):
        index = {a.name.text: a.index for a in vocab.tree.actions}
        shares = ", ".join(f"{n} {100 * float(np.mean(labels == index[n])):.1f} %"
                           for n in exported_only
                           if any(f"'{n}'" in d.message for d in unfavoured))
        block.append(f"# kfr: allow {UNFAVOURED_CODE} -- declared by the export to hold "
                     "learned scores, favoured by no rule; the agent's share of the states: "
                     + shares)
        text = render(vocab.text, vocab.tree, flags, inputs, block, rules)
        tree, diagnostics = parse(strip_bom(text), filename, spaces)
    if tree is None or has_errors(diagnostics):
        raise DiagnosticsError(f"the distilled text does not check: {summary(diagnostics)} "
                               "(please report this as a bug, with the run directory)",
                               diagnostics, {filename: strip_bom(text)})
    reread = _compile(tree, n_actions, obs_dim)
    if not np.array_equal(_rules_action(reread, heldout), _rules_action(final, heldout)):
        raise KfdqnError("the distilled text does not read back to the rules induced",
                         hint="please report this as a bug, with the run directory")
    notes = [f"{d.code}: {d.message}" for d in diagnostics]

    first = seed_base("returns", settings.seed)
    returns: dict[str, Any] = {}
    policies = [("distilled", _rules_chooser(final)), ("agent", agent),
                ("written", _rules_chooser(written_module))]
    if exported is not None:
        policies.append(("exported", _rules_chooser(exported)))
    for key, choose in policies:
        if key == "written" and not vocab.written.rules:
            returns[key] = None
            continue
        played = rollouts(env_id, choose, settings.episodes, first, max_steps,
                          keep_states=False)
        returns[key] = _stats(played.returns)
        known = [s for s in played.successes if s is not None]
        returns[key]["success_rate"] = (sum(known) / len(known)) if known else None

    report: dict[str, Any] = {
        "run_dir": str(run_dir),
        "algo": policy.algo,
        "env_id": env_id,
        "vocabulary": vocab.name,
        "rules": {"user": len(vocab.tree.rules), "new": len(rules),
                  "total": len(vocab.tree.rules) + len(rules)},
        "new_rules": [{"name": r.name.text if r.name else "", "conditions": list(c.conditions),
                       "action": c.favour.action, "support": c.support,
                       "agreement": c.agreement, "gain": c.gain}
                      for r, c in zip(rules, selection.chosen, strict=True)],
        "new_inputs": [i.name.text for i in inputs],
        "flagged": flagged,
        "consequents": consequents,
        "states": {"train": int(len(states)), "dagger": dagger_states, "check": int(len(check)),
                   "heldout": int(len(heldout))},
        "fidelity": {"distilled": fidelity, "file_rules": fidelity_file,
                     "written_rules": fidelity_written,
                     "train": selection.fidelity_after,
                     "check": selection.check_fidelity},
        "rules_cut": selection.cut,
        "returns": returns,
        "return_seeds": {"first": first, "episodes": settings.episodes},
        "settings": {k: (str(v) if isinstance(v, Path) else v)
                     for k, v in asdict(settings).items()},
        "lint_warnings": notes,
        "seconds": time.perf_counter() - started,
        "cpu_seconds": time.process_time() - started_cpu,
    }
    return DistillResult(text, vocab.user_file, report, notes)
