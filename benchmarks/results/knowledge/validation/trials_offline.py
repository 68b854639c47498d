"""Offline check of the final trials on finished runs (validation seeds only):
per run, each controller plays K greedy episodes (reset seeds 70000+seed*10+k), the
best mean is "deployed"; print its test return (the bench's test: seed 10000+seed,
20 episodes, reset once) beside the leader's (test.json) and each controller's."""
import json, sys
from pathlib import Path
import numpy as np
from kfdqn.training.evaluate import load_agent
from kfdqn.envs.lookup import make_env

K = 5
def play(env, agent, policy, seeds, cap):
    out = []
    for i, s in enumerate(seeds):
        obs, _ = env.reset(seed=s)
        total, n, done = 0.0, 0, False
        while not done:
            obs, r, term, trunc, _ = env.step(agent.greedy_action(np.asarray(obs, np.float32), policy))
            total += r; n += 1
            done = term or trunc or (cap and n >= cap)
        out.append(total)
    return out
def test(env, agent, policy, seed, episodes):
    out = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        total, done, n = 0.0, False, 0
        while not done:
            obs, r, term, trunc, _ = env.step(agent.greedy_action(np.asarray(obs, np.float32), policy))
            total += r; n += 1; done = term or trunc
        out.append(total)
    return float(np.mean(out))
for run in sys.argv[1:]:
    run = Path(run)
    config, agent = load_agent(run)
    env = make_env(config.env_id)
    seed = config.seed
    tests_n = json.loads((run / "test.json").read_text())["result"]["episodes"]
    played = {p: play(env, agent, p, [70000 + seed * 10 + k for k in range(K)], config.max_episode_steps)
              for p in ("hybrid", "q", "rules")}
    tests = {p: test(env, agent, p, 10000 + seed, tests_n) for p in ("hybrid", "q", "rules")}
    leader_test = json.loads((run / "test.json").read_text())["result"]["mean_return"]
    row = {"run": f"{run.parent.parent.name}/{run.name}", "leader": agent.leader, "leader_test": leader_test,
           "tests": tests, "played": played}
    for k in (3, 5):
        trials = {p: np.mean(v[:k]) for p, v in played.items()}
        row[f"win{k}"] = max(("hybrid", "q", "rules"), key=lambda p: trials[p])
    print(f"{row['run']}: leader {agent.leader} {leader_test:.1f} | K3 {row['win3']} {tests[row['win3']]:.1f} | K5 {row['win5']} {tests[row['win5']]:.1f} | tests "
          + " ".join(f"{p}={v:.1f}" for p, v in tests.items()), flush=True)
    with open("/work/notes/selsim.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")
