"""Every published block in README.md and docs/ is what the publish command renders from
the committed results, and a changed committed number makes that check fail."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from fxdelay.reports import publish
from fxdelay.reports.wording import interval as iv
from fxdelay.reports.wording import paired_t_interval, seeds_text, verdict

REPO = publish.REPO
RESULTS = REPO / "docs" / "results"


def test_every_published_block_is_up_to_date():
    stale = publish.stale_blocks(REPO)
    assert not stale, (
        "these blocks differ from what `python -m fxdelay.reports.publish` renders from "
        f"docs/results/ (run it, or fix the results file): {stale}"
    )


def test_documents_use_known_blocks_and_some_exist():
    names = set()
    for doc in publish.documents(REPO):
        names |= {m["name"] for m in publish.BLOCK.finditer(doc.read_text())}
    assert names <= set(publish.BLOCKS)
    assert {"learning.headline", "control.table", "trading.decomposition"} <= names


def _copy_results(tmp_path):
    dst = tmp_path / "results"
    shutil.copytree(RESULTS, dst, ignore=shutil.ignore_patterns("trials", "*.png"))
    return dst


def test_changing_one_committed_number_makes_the_check_fail(tmp_path):
    results = _copy_results(tmp_path)
    assert publish.stale_blocks(REPO, results) == []
    stats = results / "trading_2019" / "stats_5seeds.csv"
    d = pd.read_csv(stats)
    row = d.index[d["policy"] == "expert_seed0"][0]
    d.loc[row, "Return [%]"] += 1.0  # one number, one seed
    d.to_csv(stats, index=False)
    stale = publish.stale_blocks(REPO, results)
    assert stale == ["docs/statistics.md: trading.decomposition"], stale
    # and one number of the default's study: the README's headline goes stale
    learn = results / "learning_2019" / "decomposition.csv"
    d = pd.read_csv(learn)
    d.loc[(d["quantity"] == "dida") & (d["seed"].astype(str) == "0"), "estimate"] += 1.0
    d.to_csv(learn, index=False)
    stale = publish.stale_blocks(REPO, results)
    assert "README.md: learning.headline" in stale, stale


def test_changing_a_control_score_makes_the_check_fail(tmp_path):
    results = _copy_results(tmp_path)
    f = results / "control" / "walker2d-dida" / "summary.csv"
    d = pd.read_csv(f)
    d.loc[0, "final"] += 100.0
    d.to_csv(f, index=False)
    stale = publish.stale_blocks(REPO, results)
    assert any(s.endswith("control.table") for s in stale), stale


def test_render_refuses_unknown_and_unclosed_blocks(tmp_path):
    r = publish.Results(RESULTS)
    with pytest.raises(publish.PublishError, match="unknown block 'nope'"):
        publish.render("<!-- publish:nope -->\nx\n<!-- /publish -->\n", r, "doc.md")
    with pytest.raises(publish.PublishError, match="not closed"):
        publish.render("<!-- publish:control.table -->\nx\n", r, "doc.md")
    with pytest.raises(publish.PublishError, match="is missing"):
        publish.Results(tmp_path).csv("trading_2019/stats_5seeds.csv")


def test_render_rewrites_only_the_block():
    r = publish.Results(RESULTS)
    text = "before\n<!-- publish:control.headline -->\nstale 0.99\n<!-- /publish -->\nafter\n"
    out = publish.render(text, r)
    assert out.startswith("before\n<!-- publish:control.headline -->\n| task")
    assert out.endswith("<!-- /publish -->\nafter\n")
    assert "stale" not in out
    assert publish.render(out, r) == out


def test_wording_comes_from_the_interval():
    assert verdict(iv(-1.45, -4.35, 1.47)) == (
        "no detectable difference (-1.45, interval [-4.35, +1.47])"
    )
    assert verdict(iv(0.84, 0.30, 1.43)) == "+0.84 [+0.30, +1.43], more than noise"
    assert verdict(iv(-0.5, -0.9, -0.1)).endswith("more than noise")
    assert verdict(iv(0.0, 0.0, 0.0)) == "identical in every pair (the two never differ)"


def test_seed_spread_is_ddof_1_and_one_seed_says_so():
    assert seeds_text([1.0, 2.0, 3.0]) == "+2.00 ± 1.00"  # ddof = 0 would give 0.82
    assert seeds_text([4532.357], 1, sign=False) == "4532.4 (1 seed)"


def test_paired_t_interval_by_hand():
    # diffs 1, 2, 3: mean 2, sd 1, se 1/sqrt(3), t(0.975, 2) = 4.302653: half-width 2.48
    out = paired_t_interval([1.0, 2.0, 3.0])
    assert out.estimate == pytest.approx(2.0)
    assert out.high - out.estimate == pytest.approx(4.302653 / 3**0.5, rel=1e-6)
    assert not out.excludes_zero  # low = -0.48
    assert paired_t_interval([2.0, 3.0, 4.0]).excludes_zero  # low = +0.52


def test_cli_check_exits_zero_when_up_to_date(capsys):
    assert publish.main(["--check"]) == 0
    assert "up to date" in capsys.readouterr().out


def test_learning_blocks_from_the_long_decomposition(tmp_path):
    """The issue-18 study's long table (world, fill, seed, quantity): words from intervals,
    spread over the seeds' own estimates with ddof = 1."""
    from fxdelay.reports.blocks import learning_headline, learning_worlds

    rows = []
    for q, est in {"expert": 3.0, "naive": 2.0, "dida": 1.0, "dfqi": 2.5}.items():
        for s, e in (("0", est - 1), ("1", est + 1)):
            rows.append(("bars", "linear", 2, s, q, e, e - 5, e + 5, float("nan")))
        rows.append(("bars", "linear", 2, "mean", q, est, est - 4, est + 4, float("nan")))
    for q, (est, lo, hi) in {
        "delay_cost": (1.0, 0.2, 1.8),
        "dida_minus_naive": (-1.0, -3, 1),
    }.items():
        for s in ("0", "1"):
            rows.append(("bars", "linear", 2, s, q, est, lo, hi, 0.5))
        rows.append(("bars", "linear", 2, "mean", q, est, lo, hi, 0.04))
    cols = [
        "world",
        "fill_model",
        "seeds",
        "seed",
        "quantity",
        "estimate",
        "ci_low",
        "ci_high",
        "p_value",
    ]
    (tmp_path / "learning_2019").mkdir()
    pd.DataFrame(rows, columns=cols).to_csv(
        tmp_path / "learning_2019" / "decomposition.csv", index=False
    )
    (tmp_path / "learning_2019" / "manifest.json").write_text('{"config": {"dida_iterations": 5}}')
    r = publish.Results(tmp_path)
    head = learning_headline(r)
    assert "DIDA runs of 5 iterations" in head
    assert "| expert, 0 s | +3.00 [-1.00, +7.00] | +3.00 ± 1.41 |" in head  # sd of 2, 4 (ddof 1)
    assert "| (a) delay cost | +1.00 [+0.20, +1.80], more than noise |" in head
    assert "no detectable difference (-1.00, interval [-3.00, +1.00])" in head
    assert "| (c) DIDA − imitator@0 s | — | — |" in head  # not in the file: a dash, not a number
    assert learning_worlds(r).count("| bars | linear | 2 |") == 1


def test_hc_diagnostics_block_from_a_profile_file(tmp_path):
    """The diagnostics block reads each committed profiles.json: means over action dims,
    speeds, and the state-prediction error per pending step (or "not measured")."""
    import json

    from fxdelay.reports import blocks

    prof = {
        "seed": 1,
        "imitation_mse_per_dim": [0.1, 0.3],
        "mean_abs_action_imitator": [0.5, 0.7],
        "mean_abs_action_expert": [0.8, 0.6],
        "speed_imitator_mean": 4.0,
        "speed_expert_undelayed_mean": 9.5,
        "trial": "reports/ctrl/hc-x-50it/trials/HalfCheetah-v5-d5/dida/seed1",
    }
    folder = tmp_path / blocks.HC_DIAGNOSTICS[1]
    folder.mkdir(parents=True)
    both = {
        "a": prof,
        "b": {**prof, "state_prediction_mse_per_step": [0.01, 0.25], "trial": "reports/rerun/gone"},
    }
    (folder / "profiles.json").write_text(json.dumps(both))
    # the profiled run's own steps come from its committed summary, for that seed
    run = tmp_path / "control" / "hc-x-50it"
    run.mkdir(parents=True)
    (run / "summary.csv").write_text(
        "method,seed,env_steps\ndida,0,200000\ndida,1,500000\nexpert,1,0\n"
    )
    md = blocks.control_hc_diagnostics(publish.Results(tmp_path))
    assert (
        "| a | 500,000 | 1 | 0.200 | 0.600 | 0.700 | 4.00 | 9.50 | not measured "
        "| `hc-diagnostics-e/` |" in md
    )
    assert "| b | not committed | 1 | 0.200 | 0.600 | 0.700 | 4.00 | 9.50 | 0.010, 0.250 |" in md


def test_delay_sweep_folders_stay_out_of_the_delay_5_tables(tmp_path):
    """A sweep at delays 0 and 10 beside a delay-5 run: the at-scale table and findings
    read the delay-5 rows only (pooled, one seed would count once per delay and a delay-0
    run would be paired with a delay-5 one)."""
    from fxdelay.reports import blocks

    cols = "env,delay,noise,method,seed,env_steps,final,final_normalised,expert_undelayed,expert_naive,random"
    at5 = [
        f"Pendulum-v1,5.0,,{m},{s},50000,-200,0.9,-150,-700,-1200"
        for m in ("dida", "a-sac")
        for s in (0, 1)
    ]
    sweep = [
        f"Pendulum-v1,{d},,{m},{s},20000,-1000,0.1,-150,-900,-1200"
        for d in (0.0, 10.0)
        for m in ("dida", "a-sac")
        for s in (0, 1)
    ]
    for folder, rows in (("pendulum-dida", at5), ("pendulum-delays", sweep)):
        (tmp_path / "control" / folder).mkdir(parents=True)
        (tmp_path / "control" / folder / "summary.csv").write_text("\n".join([cols, *rows]) + "\n")
    r = publish.Results(tmp_path)
    table = blocks.control_table(r)
    assert "pendulum-delays/" not in table and "pendulum-dida/" in table
    assert "| 2 |" in table  # 2 seeds per row, not 2 x 3 delays
    findings = blocks.control_findings(r)
    assert "paired on seeds 0, 1:" in findings and "seeds 0, 0" not in findings


def _sac_speed_md(tmp_path, results):
    """control.sac_speed rendered from a bench file holding ``results``."""
    import json

    from fxdelay.reports import blocks

    payload = {
        "command": "python benchmarks/bench_control_sac.py",
        "measured_at_utc": "2026-01-01 00:00",
        "what": "training steps/s",
        "machine": {"cores": 2, "load_average": [1.0, 1.0, 1.0]},
        "results": results,
    }
    f = tmp_path / blocks.BENCH_CONTROL_SAC
    f.parent.mkdir(parents=True)
    f.write_text(json.dumps(payload))
    return blocks.control_sac_speed(publish.Results(tmp_path))


def test_sac_speed_block_per_cpu_second_by_hand(tmp_path):
    """Ratios are per CPU-second against SB3 SAC (not the file's wall-clock ratios), and a
    200k run costs 200,000 / rate / 60 CPU-minutes: 100 steps per CPU-s -> 33 minutes."""
    case = {"steps": 1000, "steps_per_cpu_s": 100.0, "ratio_to_sb3_sac": 9.9}
    results = {
        "sb3_sac": case,
        "sbx_sac": {**case, "steps_per_cpu_s": 150.0, "versions": {"sbx-rl": "0.28.0"}},
    }
    md = _sac_speed_md(tmp_path, results)
    assert "| SB3 SAC (the baselines' implementation) | 1,000 | 1 | 100.0 | 1.00 | 33 |" in md
    assert "| SBX SAC (JAX, `sbx-rl`) (sbx-rl 0.28.0) | 1,000 | 1 | 150.0 | 1.50 | 22 |" in md
    assert "train every 50" not in md  # a case the file lacks is left out, not made up
    assert "carry no interval" in md


def test_sac_speed_block_rounds_give_t_intervals_by_hand(tmp_path):
    """Three rounds: SB3 at 100 steps per CPU-s each round, SBX at 150, 160, 170. Ratios
    per round 1.5, 1.6, 1.7: mean 1.6, std 0.1, se 0.1/sqrt(3), t(0.975, 2) = 4.303, so
    1.6 ± 0.248 = [1.35, 1.85], faster beyond noise; SBX's rate 160 ± 4.303 * 10/sqrt(3)
    = [135.2, 184.8], and 200,000 / 160 / 60 = 20.8 CPU-minutes."""

    def case(rates, steps=1000):
        return {
            "steps": steps,
            "steps_per_cpu_s": sum(rates) / len(rates),
            "runs": [{"steps": steps, "steps_per_cpu_s": x} for x in rates],
        }

    results = {
        "sb3_sac": case([100.0, 100.0, 100.0]),
        "sbx_sac": case([150.0, 160.0, 170.0]),
        "sb3_sac_train_every_50": case([90.0, 100.0, 110.0]),
        "sb3_trpo": case([50.0, 60.0, 70.0], steps=8192),
    }
    md = _sac_speed_md(tmp_path, results)
    assert (
        "| SB3 SAC (the baselines' implementation) | 1,000 | 3 | 100.0 [100.0, 100.0] | 1.00 | 33 |"
        in md
    )
    assert "| 1,000 | 3 | 160.0 [135.2, 184.8] | 1.60 [1.35, 1.85] | 21 |" in md
    assert "SBX SAC: faster than SB3 SAC beyond noise" in md
    # ratios 0.9, 1.0, 1.1: the interval [0.75, 1.25] holds 1
    assert "| 1,000 | 3 | 100.0 [75.2, 124.8] | 1.00 [0.75, 1.25] | 33 |" in md
    assert 'SB3 SAC, "train every 50 steps": no detectable difference from SB3 SAC' in md
    # ratios 0.5, 0.6, 0.7: [0.35, 0.85] excludes 1 on the slow side
    assert "SB3-contrib TRPO: slower than SB3 SAC beyond noise" in md


def test_variants_seeds_block_signs_by_hand(tmp_path):
    """Per seed, variant − today's DIDA and − the study's best, and the count of seeds on
    each side of 0 at the three decimals shown (a difference shown as 0.000 is neither)."""
    import csv
    import json

    from fxdelay.reports import blocks

    task, budget = "HalfCheetah-v5-d5", 200_000
    refs = {"undelayed": [100.0] * 3, "naive": [0.0] * 3, "random": [0.0] * 3}
    # normalised = score / 100: today 0.5, 0.5, 0.5; belief 0.6, 0.55, 0.5004;
    # rollout 0.7, 0.4, 0.5 (mean 0.533 < belief's 0.550, so belief is the study's best)
    runs = {
        "halfcheetah-dida": (50.0, 50.0, 50.0),
        "hc-belief-20it": (60.0, 55.0, 50.04),
        "hc-rollout-20it": (70.0, 40.0, 50.0),
    }
    for folder, scores in runs.items():
        base = tmp_path / "control" / folder / task
        base.mkdir(parents=True)
        with open(base / "curves.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["method", "seed", "x_steps", "own_steps", "score"])
            w.writerows(("dida", s, budget, budget, v) for s, v in enumerate(scores))
        (base / "results.json").write_text(json.dumps({"seeds": [0, 1, 2], "references": refs}))
    md = blocks.control_variants_seeds(publish.Results(tmp_path))
    assert (
        "| HalfCheetah-v5-d5 | 200,000 | belief (c) | 0: +0.100, 1: +0.050, 2: 0.000 "
        "| 2 higher, 0 lower, 1 equal (of 3) |  |  |" in md
    )
    assert (
        "| HalfCheetah-v5-d5 | 200,000 | rollout (e) | 0: +0.200, 1: -0.100, 2: 0.000 "
        "| 1 higher, 1 lower, 1 equal (of 3) | vs belief (c): 0: +0.100, 1: -0.150, 2: 0.000 "
        "| 1 higher, 1 lower, 1 equal (of 3) |" in md
    )
    assert "mse (today's DIDA)" not in md  # today's DIDA is the yardstick, not a row
