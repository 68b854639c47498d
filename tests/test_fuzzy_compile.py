"""The compiled knowledge module computes what the language says it means.

Each generated file is evaluated twice: by the compiled `FuzzyKnowledge` (float64) and
by the plain-Python reference evaluator, on random observations; they must agree to
1e-9. The generator covers every construct: obs[i], min/max/mean over slices, abs;
gaussian, triangle, trapezoid (with shoulders), sigmoid (rising and falling), keyword
parameters; hedges, IS NOT, NOT, AND, OR (both modes), parentheses (nesting), weights;
shared and per-action output terms, defaults, learned `@` consequents.
"""

from __future__ import annotations

import copy
import random

import pytest
import torch

from kfdqn.dsl import ast as A
from kfdqn.fuzzy import KnowledgeCompileError, ObservationError, compile_knowledge
from kfdqn.fuzzy.reference import evaluate

OBS_DIM = 6


def _n(text: str) -> A.Name:
    return A.Name(text)


def _num(value: float) -> A.Number:
    return A.Number(float(value))


def _mf(kind: str, *values: float, keywords: bool = False) -> A.MembershipFn:
    names = A.MEMBERSHIP_PARAMS[kind]
    params = tuple(
        A.Param(_num(v), _n(name) if keywords else None)
        for name, v in zip(names, values, strict=True)
    )
    if keywords:
        params = tuple(reversed(params))  # keyword order must not matter
    return A.MembershipFn(kind, params)


def _random_mf(rng: random.Random) -> A.MembershipFn:
    kind = rng.choice(["gaussian", "triangle", "trapezoid", "sigmoid"])
    keywords = rng.random() < 0.3
    if kind == "gaussian":
        return _mf(kind, rng.uniform(-2, 2), rng.uniform(0.2, 2), keywords=keywords)
    if kind == "sigmoid":
        slope = rng.uniform(0.5, 6) * rng.choice([-1, 1])
        return _mf(kind, rng.uniform(-2, 2), slope, keywords=keywords)
    count = 3 if kind == "triangle" else 4
    points = sorted(rng.uniform(-3, 3) for _ in range(count))
    # Shoulders: collapse the first and/or the last pair now and then.
    if rng.random() < 0.3:
        points[1] = points[0]
    if rng.random() < 0.3:
        points[-1] = points[-2]
    return _mf(kind, *points, keywords=keywords)


def _random_expr(rng: random.Random) -> A.InputExpr:
    choice = rng.random()
    if choice < 0.4:
        expr: A.InputExpr = A.ObsIndex(rng.randrange(-OBS_DIM, OBS_DIM))
    else:
        start = rng.choice([None, 0, 1, 2, -4])
        stop = rng.choice([None, 4, 5, -1])
        if len(range(OBS_DIM)[slice(start, stop)]) == 0:
            start, stop = 0, 3
        expr = A.Feature(rng.choice(["min", "max", "mean"]), A.ObsSlice(start, stop))
    for _ in range(rng.choice([0, 0, 1, 2])):
        expr = A.Abs(expr)
    return expr


def _random_antecedent(rng: random.Random, sets: list[tuple[str, str]], depth: int):
    if depth == 0 or rng.random() < 0.3:
        input_name, set_name = rng.choice(sets)
        hedges = tuple(rng.choice(["very", "somewhat"]) for _ in range(rng.choice([0, 0, 1, 2])))
        return A.Is(_n(input_name), _n(set_name), hedges, negated=rng.random() < 0.2)
    roll = rng.random()
    if roll < 0.15:
        return A.Not(_random_antecedent(rng, sets, depth - 1))
    operands = tuple(_random_antecedent(rng, sets, depth - 1) for _ in range(rng.randint(2, 4)))
    return A.And(operands) if roll < 0.6 else A.Or(operands)


def random_tree(seed: int) -> A.KnowledgeFile:
    rng = random.Random(seed)
    items: list[A.Item] = [A.Header(_n(f"random{seed}"))]
    if rng.random() < 0.5:
        items.append(A.Option(_n("or"), _n(rng.choice(["max", "probsum"]))))
    sets: list[tuple[str, str]] = []
    for i in range(rng.randint(1, 4)):
        set_defs = []
        for j in range(rng.randint(1, 3)):
            set_defs.append(A.SetDef(_n(f"s{j}"), _random_mf(rng)))
            sets.append((f"x{i}", f"s{j}"))
        items.append(A.Input(_n(f"x{i}"), _random_expr(rng), _num(-3), _num(3), tuple(set_defs)))
    n_actions = rng.randint(2, 4)
    terms = {"low": rng.uniform(-1, 0), "mid": 0.25, "high": rng.uniform(0.5, 2)}
    items.append(A.OutputBlock(tuple(A.OutputTerm(_n(k), _num(v)) for k, v in terms.items()),
                               _n("low")))
    own_terms: dict[str, set[str]] = {}
    for a in range(n_actions):
        own = None
        if rng.random() < 0.3:
            own = A.OutputBlock((A.OutputTerm(_n("push"), _num(rng.uniform(-2, 2))),),
                                _n("push") if rng.random() < 0.5 else None)
            own_terms[f"a{a}"] = {"push"}
        items.append(A.Action(_n(f"a{a}"), a, own))
    for k in range(rng.randint(1, 7)):
        consequents = []
        for a in rng.sample(range(n_actions), rng.randint(1, n_actions)):
            name = f"a{a}"
            choices = sorted(terms) + sorted(own_terms.get(name, ()))
            value = _num(rng.uniform(-2, 2)) if rng.random() < 0.25 else None
            consequents.append(A.Consequent(_n(name), _n(rng.choice(choices)), value))
        weight = _num(rng.uniform(0.1, 1.5)) if rng.random() < 0.3 else None
        rule_name = _n(f"r{k}") if rng.random() < 0.5 else None
        items.append(A.Rule(_random_antecedent(rng, sets, rng.randint(0, 3)),
                            tuple(consequents), rule_name, weight))
    return A.KnowledgeFile(tuple(items))


def random_obs(seed: int, count: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return (torch.rand(count, OBS_DIM, generator=generator, dtype=torch.float64) - 0.5) * 7


def _check_against_reference(knowledge, tree, obs, *, learned: bool = False) -> None:
    values = knowledge.learned_values() if learned else None
    theta = knowledge.theta.detach().tolist()
    with torch.no_grad():
        scores = knowledge(obs)
        firing = knowledge.firing(obs)
        zeta = knowledge.zeta(obs)
        probs = knowledge.probs(obs)
        actions = knowledge.greedy_action(obs)
    for b in range(obs.shape[0]):
        ref = evaluate(tree, obs[b].tolist(), theta=theta,
                       memberships=values.memberships if values else None)
        assert scores[b].tolist() == pytest.approx(ref.scores, abs=1e-9, rel=0)
        assert firing[b].tolist() == pytest.approx([r.firing for r in ref.rules], abs=1e-9, rel=0)
        assert zeta[b].tolist() == pytest.approx([r.zeta for r in ref.rules], abs=1e-9, rel=0)
        assert probs[b].tolist() == pytest.approx(ref.probs, abs=1e-9, rel=0)
        if max(ref.probs) - sorted(ref.probs)[-2] > 1e-9:
            assert int(actions[b]) == ref.action


@pytest.mark.parametrize("seed", range(40))
def test_compiled_module_equals_the_reference_evaluator(seed: int) -> None:
    tree = random_tree(seed)
    knowledge = compile_knowledge(tree, dtype=torch.float64)
    _check_against_reference(knowledge, tree, random_obs(seed, 24))


@pytest.mark.parametrize("seed", range(12))
def test_learned_memberships_still_mean_what_the_reference_says(seed: int) -> None:
    tree = random_tree(1000 + seed)
    knowledge = compile_knowledge(tree, learn_memberships=True, dtype=torch.float64)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for parameter in knowledge.parameters():
            parameter.add_(0.2 * torch.randn(parameter.shape, generator=generator,
                                             dtype=parameter.dtype))
    _check_against_reference(knowledge, tree, random_obs(seed, 16), learned=True)


def test_every_construct_is_generated() -> None:
    """Guard the generator: the equality tests above are only as broad as it is."""
    seen: set[str] = set()

    def walk(node) -> None:
        seen.add(type(node).__name__)
        if isinstance(node, A.Is):
            seen.update(node.hedges)
            if node.negated:
                seen.add("IS NOT")
        for child in getattr(node, "operands", ()):
            walk(child)
        if isinstance(node, A.Not):
            walk(node.operand)

    def walk_expr(expr) -> None:
        seen.add(type(expr).__name__)
        if isinstance(expr, A.Feature):
            seen.add(expr.func)
        if isinstance(expr, A.Abs):
            walk_expr(expr.arg)

    for seed in range(40):
        tree = random_tree(seed)
        for option in tree.options:
            seen.add(f"or={option.value.text}")
        for inp in tree.inputs:
            walk_expr(inp.expr)
            for set_def in inp.sets:
                seen.add(set_def.mf.kind)
        for rule in tree.rules:
            walk(rule.antecedent)
            if rule.weight is not None:
                seen.add("weight")
            if any(c.value is not None for c in rule.consequents):
                seen.add("@value")
        if any(a.terms is not None for a in tree.actions):
            seen.add("own terms")
    expected = {
        "Is", "Not", "And", "Or", "very", "somewhat", "IS NOT", "ObsIndex", "Feature", "Abs",
        "min", "max", "mean", "gaussian", "triangle", "trapezoid", "sigmoid", "or=max",
        "or=probsum", "weight", "@value", "own terms",
    }
    assert expected <= seen


# --- hand-made trees for specific behaviour ------------------------------------


def cartpole_like(extra_items: tuple = ()) -> A.KnowledgeFile:
    def gauss_input(name: str, index: int) -> A.Input:
        return A.Input(_n(name), A.ObsIndex(index), _num(-1), _num(1), (
            A.SetDef(_n("left"), _mf("gaussian", -0.5, 0.4)),
            A.SetDef(_n("right"), _mf("gaussian", 0.5, 0.4)),
        ))

    def rule(side_a: str, side_v: str, action: str) -> A.Rule:
        return A.Rule(A.And((A.Is(_n("angle"), _n(side_a)), A.Is(_n("velocity"), _n(side_v)))),
                      (A.Consequent(_n(action), _n("large")),))

    return A.KnowledgeFile((
        gauss_input("angle", 2), gauss_input("velocity", 3),
        A.Action(_n("move_left"), 0), A.Action(_n("move_right"), 1),
        A.OutputBlock((A.OutputTerm(_n("small"), _num(0)), A.OutputTerm(_n("large"), _num(1))),
                      _n("small")),
        rule("left", "left", "move_left"), rule("left", "right", "move_right"),
        rule("right", "right", "move_right"), rule("right", "left", "move_left"),
        *extra_items,
    ))


def test_theta_starts_from_the_output_terms_and_is_trainable() -> None:
    knowledge = compile_knowledge(cartpole_like())
    assert knowledge.theta.shape == (2, 4)
    assert knowledge.theta.tolist() == [[1, 0, 0, 1], [0, 1, 1, 0]]
    assert knowledge.theta.requires_grad
    assert knowledge.rule_labels == ["#0", "#1", "#2", "#3"]
    assert knowledge.action_names == ["move_left", "move_right"]
    obs = torch.randn(8, 4)
    knowledge(obs).square().sum().backward()
    assert knowledge.theta.grad is not None and knowledge.theta.grad.abs().sum() > 0
    frozen = [p for n, p in knowledge.named_parameters() if n != "theta"]
    assert frozen == []


def test_float32_by_default() -> None:
    knowledge = compile_knowledge(cartpole_like())
    assert knowledge(torch.zeros(3, 4)).dtype == torch.float32
    assert knowledge(torch.zeros(3, 4, dtype=torch.float64)).dtype == torch.float32


def test_membership_gradients_flow_when_learned() -> None:
    tree = random_tree(7)
    knowledge = compile_knowledge(tree, learn_memberships=True, dtype=torch.float64)
    names = {n for n, _ in knowledge.named_parameters()}
    assert "theta" in names and len(names) > 1
    knowledge(random_obs(7, 64)).sum().backward()
    for name, parameter in knowledge.named_parameters():
        assert parameter.grad is not None, name
        assert torch.isfinite(parameter.grad).all(), name
    assert any(p.grad.abs().sum() > 0 for n, p in knowledge.named_parameters() if n != "theta")


@pytest.mark.parametrize("seed", [3, 11, 21])
def test_gradcheck_over_theta_and_memberships(seed: int) -> None:
    tree = random_tree(seed)
    knowledge = compile_knowledge(tree, learn_memberships=True, dtype=torch.float64)
    obs = random_obs(seed, 5)
    names = [n for n, _ in knowledge.named_parameters()]
    start = tuple(p.detach().clone().requires_grad_(True) for _, p in knowledge.named_parameters())

    def scores(*params: torch.Tensor) -> torch.Tensor:
        return torch.func.functional_call(knowledge, dict(zip(names, params, strict=True)), (obs,))

    assert torch.autograd.gradcheck(scores, start, eps=1e-6, atol=1e-6)


def test_batch_of_one_agrees_with_a_batch_of_4096() -> None:
    tree = random_tree(5)
    knowledge = compile_knowledge(tree)
    obs = random_obs(5, 4096).float()
    with torch.no_grad():
        batched = knowledge(obs)
        for b in (0, 1, 777, 4095):
            assert torch.allclose(knowledge(obs[b : b + 1])[0], batched[b], atol=1e-6, rtol=0)
            assert torch.allclose(knowledge(obs[b]), batched[b], atol=1e-6, rtol=0)


def test_deepcopy_and_state_dict_round_trip() -> None:
    tree = random_tree(9)
    for learn in (False, True):
        knowledge = compile_knowledge(tree, learn_memberships=learn)
        obs = random_obs(9, 10).float()
        twin = copy.deepcopy(knowledge)
        with torch.no_grad():
            for parameter in twin.parameters():
                parameter.add_(0.3)
            twin.score_scale.fill_(2.5)
        assert not torch.allclose(twin(obs), knowledge(obs))
        knowledge.load_state_dict(twin.state_dict())
        assert torch.equal(knowledge(obs), twin(obs))
        assert torch.equal(knowledge.probs(obs), twin.probs(obs))


def test_loading_frozen_membership_parameters_refreshes_them() -> None:
    knowledge = compile_knowledge(cartpole_like())
    state = knowledge.state_dict()
    state["gaussian_center"] = state["gaussian_center"] + 0.25
    fresh = compile_knowledge(cartpole_like())
    fresh.load_state_dict(state)
    assert fresh.learned_values().memberships[("angle", "left")]["center"] == pytest.approx(-0.25)
    ref = evaluate(cartpole_like(), [0, 0, 0.1, -0.2],
                   memberships=fresh.learned_values().memberships)
    got = fresh(torch.tensor([0, 0, 0.1, -0.2]))
    assert got.tolist() == pytest.approx(ref.scores, abs=1e-6)


def test_learned_values_name_every_parameter_and_theta_cell() -> None:
    tree = random_tree(4)
    knowledge = compile_knowledge(tree, learn_memberships=True, dtype=torch.float64)
    values = knowledge.learned_values()
    for inp in tree.inputs:
        for set_def in inp.sets:
            params = values.memberships[(inp.name.text, set_def.name.text)]
            assert tuple(params) == A.MEMBERSHIP_PARAMS[set_def.mf.kind]
    assert len(values.theta) == knowledge.theta.numel()


def test_learned_breakpoints_stay_ordered_and_sigmas_positive() -> None:
    tree = A.KnowledgeFile((
        A.Input(_n("x"), A.ObsIndex(0), _num(-3), _num(3), (
            A.SetDef(_n("g"), _mf("gaussian", 0, 0.5)),
            A.SetDef(_n("t"), _mf("triangle", -1, 0, 1)),
            A.SetDef(_n("shoulder"), _mf("trapezoid", -2, -2, 0, 1)),
        )),
        A.Action(_n("a"), 0), A.Action(_n("b"), 1),
        A.OutputBlock((A.OutputTerm(_n("one"), _num(1)),), _n("one")),
        A.Rule(A.Is(_n("x"), _n("g")), (A.Consequent(_n("a"), _n("one")),)),
        A.Rule(A.Is(_n("x"), _n("t")), (A.Consequent(_n("b"), _n("one")),)),
        A.Rule(A.Is(_n("x"), _n("shoulder")), (A.Consequent(_n("b"), _n("one")),)),
    ))
    knowledge = compile_knowledge(tree, learn_memberships=True, dtype=torch.float64)
    with torch.no_grad():
        for parameter in knowledge.parameters():
            parameter.sub_(50.0)  # push every raw value far negative
    values = knowledge.learned_values().memberships
    assert values[("x", "g")]["sigma"] > 0
    t = values[("x", "t")]
    assert t["a"] <= t["b"] <= t["c"]
    s = values[("x", "shoulder")]
    assert s["a"] == s["b"] <= s["c"] <= s["d"]  # the shoulder stays a shoulder


def test_shoulders_and_falling_sigmoid_shapes() -> None:
    tree = A.KnowledgeFile((
        A.Input(_n("x"), A.ObsIndex(0), _num(-3), _num(3), (
            A.SetDef(_n("left"), _mf("triangle", -1, -1, 0)),
            A.SetDef(_n("right"), _mf("trapezoid", 0, 1, 2, 2)),
            A.SetDef(_n("falling"), _mf("sigmoid", 0, -4)),
        )),
        A.Action(_n("a"), 0),
        A.OutputBlock((A.OutputTerm(_n("one"), _num(1)),), _n("one")),
        A.Rule(A.Is(_n("x"), _n("left")), (A.Consequent(_n("a"), _n("one")),)),
    ))
    knowledge = compile_knowledge(tree, dtype=torch.float64)
    mu = knowledge.memberships(torch.tensor([[-5.0], [-0.5], [0.5], [1.5], [9.0]]))
    left, right, falling = mu[:, 0].tolist(), mu[:, 1].tolist(), mu[:, 2].tolist()
    assert left == pytest.approx([1.0, 0.5, 0.0, 0.0, 0.0])
    assert right == pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0])
    assert falling[0] > 0.99 and falling[-1] < 0.01


def test_greedy_ties_go_to_the_lowest_index() -> None:
    # Nothing but a rule giving both actions the same score: a tie everywhere.
    tree = cartpole_like()
    knowledge = compile_knowledge(tree, n_actions=3)
    with torch.no_grad():
        knowledge.theta.fill_(0.5)
    assert knowledge.greedy_action(torch.randn(16, 4)).tolist() == [0] * 16
    with torch.no_grad():
        knowledge.theta[0].fill_(0.0)
    assert knowledge.greedy_action(torch.randn(16, 4)).tolist() == [1] * 16


def test_score_scale_sharpens_probs() -> None:
    obs = torch.tensor([[0, 0, -0.5, -0.5]])
    soft = compile_knowledge(cartpole_like()).probs(obs)
    sharp = compile_knowledge(cartpole_like(), score_scale=10.0).probs(obs)
    assert sharp[0, 0] > soft[0, 0] > 0.5


def test_extra_env_actions_get_the_default_term() -> None:
    knowledge = compile_knowledge(cartpole_like(), n_actions=3)
    assert knowledge.action_names == ["move_left", "move_right", "action_2"]
    assert knowledge.theta[2].tolist() == [0, 0, 0, 0]


def test_action_beyond_the_env_is_a_clear_error() -> None:
    with pytest.raises(KnowledgeCompileError, match="move_right.*1 action"):
        compile_knowledge(cartpole_like(), n_actions=1)


def test_observation_too_short_is_a_clear_error() -> None:
    knowledge = compile_knowledge(cartpole_like())
    with pytest.raises(ObservationError, match="obs\\[3\\]"):
        knowledge(torch.zeros(2, 3))
    with pytest.raises(ObservationError, match="expected 4"):
        compile_knowledge(cartpole_like(), obs_dim=4)(torch.zeros(1, 5))


def test_many_rules_compile_to_a_single_level() -> None:
    knowledge = compile_knowledge(cartpole_like())
    assert len(knowledge.spec.levels) == 1
    assert [len(level.nodes) for level in knowledge.spec.levels] == [4]


def gaussian_and_tree(seed: int) -> A.KnowledgeFile:
    """Plain AND rules over gaussians (hedges and weights allowed): the paper's kind of
    knowledge, which the compiler evaluates as one exponential of a matrix product."""
    rng = random.Random(seed)
    inputs, sets = [], []
    for i in range(3):
        set_defs = []
        for j in range(2):
            set_defs.append(A.SetDef(_n(f"s{j}"), _mf("gaussian", rng.uniform(-1, 1),
                                                       rng.uniform(0.3, 1.5))))
            sets.append((f"x{i}", f"s{j}"))
        inputs.append(A.Input(_n(f"x{i}"), A.ObsIndex(i), _num(-2), _num(2), tuple(set_defs)))
    rules = []
    for _ in range(rng.randint(1, 6)):
        conditions = tuple(
            A.Is(_n(x), _n(s), tuple(rng.choice(["very", "somewhat"])
                                     for _ in range(rng.choice([0, 0, 1]))))
            for x, s in rng.sample(sets, rng.randint(1, 4))
        )
        antecedent = conditions[0] if len(conditions) == 1 else A.And(conditions)
        weight = _num(rng.uniform(0.2, 1.0)) if rng.random() < 0.3 else None
        rules.append(A.Rule(antecedent, (A.Consequent(_n(f"a{rng.randrange(2)}"), _n("hi")),),
                            weight=weight))
    return A.KnowledgeFile((
        *inputs, A.Action(_n("a0"), 0), A.Action(_n("a1"), 1),
        A.OutputBlock((A.OutputTerm(_n("lo"), _num(0)), A.OutputTerm(_n("hi"), _num(1))),
                      _n("lo")),
        *rules,
    ))


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("learn", [False, True])
def test_gaussian_and_rules_equal_the_reference(seed: int, learn: bool) -> None:
    tree = gaussian_and_tree(seed)
    knowledge = compile_knowledge(tree, learn_memberships=learn, dtype=torch.float64)
    assert knowledge._log_gaussian  # this test is about that evaluation path
    if learn:
        generator = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            for parameter in knowledge.parameters():
                parameter.add_(0.2 * torch.randn(parameter.shape, generator=generator,
                                                 dtype=parameter.dtype))
    _check_against_reference(knowledge, tree, random_obs(seed, 16) / 2, learned=learn)


def test_gaussian_and_rules_pass_gradcheck() -> None:
    tree = gaussian_and_tree(3)
    knowledge = compile_knowledge(tree, learn_memberships=True, dtype=torch.float64)
    assert knowledge._log_gaussian
    obs = random_obs(3, 5) / 2
    names = [n for n, _ in knowledge.named_parameters()]
    start = tuple(p.detach().clone().requires_grad_(True) for _, p in knowledge.named_parameters())

    def scores(*params: torch.Tensor) -> torch.Tensor:
        return torch.func.functional_call(knowledge, dict(zip(names, params, strict=True)), (obs,))

    assert torch.autograd.gradcheck(scores, start, eps=1e-6, atol=1e-6)


@pytest.mark.parametrize("seed", [2, 8])
def test_converting_the_module_to_float64_equals_compiling_in_float64(seed: int) -> None:
    tree = random_tree(seed)
    converted = compile_knowledge(tree).double()
    native = compile_knowledge(tree, dtype=torch.float64)
    obs = random_obs(seed, 32)
    with torch.no_grad():
        # float32 parameters widened to float64 differ from float64 ones in the 8th digit.
        assert torch.allclose(converted(obs), native(obs), atol=1e-6, rtol=0)
        assert converted(obs).dtype == torch.float64


def test_moving_a_bound_module_to_float64_keeps_it_right() -> None:
    tree = gaussian_and_tree(4)
    knowledge = compile_knowledge(tree)
    obs = random_obs(4, 8) / 2
    knowledge(obs.float())  # bound (and its fast path built) in float32
    knowledge.double()
    native = compile_knowledge(tree, dtype=torch.float64)
    with torch.no_grad():
        assert knowledge(obs).dtype == torch.float64
        assert torch.allclose(knowledge(obs), native(obs), atol=1e-6, rtol=0)


def test_compiler_accepts_exactly_the_or_options_lint_accepts():
    # A file that lints clean must compile, and lint must reject what the compiler would.
    from kfdqn.dsl.analysis import OPTIONS
    from kfdqn.fuzzy.spec import OR_SPELLINGS

    assert set(OR_SPELLINGS) == set(OPTIONS["or"])
