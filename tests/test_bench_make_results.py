"""benchmarks/make_results.py puts the paper's numbers beside a bench's, says "worse"
where ours is worse, and invents nothing for envs that were not run."""

from __future__ import annotations

import json

from benchmark_scripts import load_benchmark


def load_script():
    return load_benchmark("make_results")


def run(label, seed, **figures):
    return {"name": f"{label}-seed{seed}", "label": label, "seed": seed, "figures": figures}


def test_cartpole_rows_verdicts_and_missing_envs(tmp_path):
    results = {
        "settings": {"command": "kfdqn bench --env CartPole-v0 ...", "seeds": 3,
                     "episodes": 500, "test_episodes": 500},
        "versions": {"python": "3.11", "torch": "2.13"},
        "machine": {"cpu_model": "test cpu", "processor": "x", "cpu_count": 2},
        "algorithms": {"kfdqn": {"figures": {}}, "dqn": {"figures": {}}},
        "runs": [
            # MAD 0.4, 0.5, 30: median 0.5, within 5 % of the paper's 0.4813
            run("kfdqn", 0, mad=0.4, share_at_max_return=0.5),
            run("kfdqn", 1, mad=0.5, share_at_max_return=0.6),
            run("kfdqn", 2, mad=30.0, share_at_max_return=0.7),
            run("dqn", 0, test_mean_return=150.0),
        ],
    }
    (tmp_path / "CartPole-v0").mkdir()
    (tmp_path / "CartPole-v0" / "results.json").write_text(json.dumps(results))
    out = tmp_path / "RESULTS.md"
    assert load_script().main(["--results", str(tmp_path), "--out", str(out)]) == 0
    text = out.read_text()
    assert ("| MAD of the 50-episode average vs 200 | kfdqn | 0.4813 | 0.5 [0.45–15.25] "
            "(3/3) | ≈ |") in text
    # share at 200: median 60 % against the paper's 87 %
    assert "| share of training episodes at 200 | kfdqn | 87% | 60% [55%–65%] (3/3) | **worse** |" \
        in text
    assert "| test mean return | dqn | 200 | 150 [150–150] (1/1) | **worse** |" in text
    # figures no run measured are not shown as numbers
    assert "share of training episodes ≥ 100" not in text
    assert "## MountainCar-v0\n\nNot run yet: `benchmarks/classic_control.sh MountainCar-v0`." \
        in text


def test_tuned_dqn_section_puts_kfdqn_first_and_names_the_chosen_settings(tmp_path):
    results = {
        "settings": {"command": "benchmarks/tune_dqn.py --env CartPole-v0", "seeds": 2,
                     "episodes": None, "test_episodes": 100, "overrides": [],
                     "tuned_candidate": "decay10",
                     "tuned_overrides": ["exploration_initial_eps=1.0"]},
        "algorithms": {"dqn": {}, "dqn-tuned": {}, "kfdqn": {}},
        "runs": [
            run("dqn-tuned", 0, share_at_max_return=0.8),
            run("dqn-tuned", 1, share_at_max_return=0.6),
            run("kfdqn", 0, share_at_max_return=0.9),
            run("dqn", 0, share_at_max_return=0.5),
        ],
    }
    (tmp_path / "CartPole-v0-tuned-dqn").mkdir()
    (tmp_path / "CartPole-v0-tuned-dqn" / "results.json").write_text(json.dumps(results))
    out = tmp_path / "RESULTS.md"
    assert load_script().main(["--results", str(tmp_path), "--out", str(out)]) == 0
    text = out.read_text()
    section = text[text.index("### CartPole-v0: KFDQN against a tuned DQN"):]
    assert "Chosen: `decay10`, that is `exploration_initial_eps=1.0`" in section
    rows = [line for line in section.splitlines() if line.startswith("| ")][1:]
    assert rows[0].startswith("| KFDQN, paper preset | 90% [90%–90%] (1/1) |")
    assert rows[1].startswith("| DQN (paper's settings) | 50%")
    # the tuned DQN's own two seeds, not the paper-settings DQN's run
    assert rows[2].startswith("| DQN, tuned | 70% [65%–75%] (2/2) |")


def test_tuned_double_dqn_section_takes_the_rows_it_lacks_from_the_main_bench(tmp_path):
    main_bench = {
        "settings": {"command": "kfdqn bench ...", "seeds": 2, "episodes": 500,
                     "test_episodes": 100},
        "versions": {"python": "3.11", "torch": "2.13"},
        "machine": {"cpu_model": "test cpu", "processor": "x", "cpu_count": 2},
        "algorithms": {"kfdqn": {"figures": {}}, "dqn": {"figures": {}},
                       "double-dqn": {"figures": {}}, "knowledge": {"figures": {}}},
        "runs": [run("kfdqn", 0, share_at_max_return=0.9),
                 run("dqn", 0, share_at_max_return=0.5),
                 run("double-dqn", 0, share_at_max_return=0.4),
                 run("knowledge", 0, share_at_max_return=0.3)],
    }
    tuned = {
        "settings": {"command": "benchmarks/tune_dqn.py --env CartPole-v0 --algo double-dqn",
                     "seeds": 2, "episodes": 500, "test_episodes": 100, "overrides": [],
                     "tuned_candidate": "target100",
                     "tuned_overrides": ["target_update_interval=100"]},
        "algorithms": {"double-dqn-tuned": {}},
        "runs": [run("double-dqn-tuned", 0, share_at_max_return=0.7),
                 run("double-dqn-tuned", 1, share_at_max_return=0.8)],
    }
    for folder, data in (("CartPole-v0", main_bench), ("CartPole-v0-tuned-double-dqn", tuned)):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "results.json").write_text(json.dumps(data))
    out = tmp_path / "RESULTS.md"
    assert load_script().main(["--results", str(tmp_path), "--out", str(out)]) == 0
    text = out.read_text()
    section = text[text.index("### CartPole-v0: KFDQN against a tuned Double DQN"):]
    assert "Double DQN's settings were chosen on seeds the table does not use" in section
    rows = [line for line in section.splitlines() if line.startswith("| ")][1:]
    names = [row.split(" | ")[0] for row in rows]
    assert names == ["| KFDQN, paper preset (main bench)", "| DQN (paper's settings) (main bench)",
                     "| Double DQN (paper's settings) (main bench)", "| Double DQN, tuned",
                     "| rules alone (main bench)"]
    assert rows[3].startswith("| Double DQN, tuned | 75% [72.5%–77.5%] (2/2) |")
    assert "a tuned DQN" not in text  # no DQN tuning was run here


def test_findings_links_still_lead_to_their_files_from_results_md(tmp_path):
    notes = tmp_path / "results" / "MountainCar-v0" / "FINDINGS.md"
    notes.parent.mkdir(parents=True)
    notes.write_text("See [the starts](starts.md), [the rules](../../examples/a.kfr), "
                     "[the zoo](https://example.org/x.md) and [below](#test).\n")
    text = load_script().read_findings(notes, tmp_path)
    assert "[the starts](results/MountainCar-v0/starts.md)" in text
    assert "[the rules](examples/a.kfr)" in text
    assert "[the zoo](https://example.org/x.md)" in text
    assert "[below](#test)" in text
