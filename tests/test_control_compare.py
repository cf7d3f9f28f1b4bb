"""fxdelay.control.compare on hand-made sweep folders: per-seed normalisation, the paired
difference and its t interval worked by hand, budgets a method did not reach, the
summary paragraph, and the whole render."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from scipy import stats

from fxdelay.control import compare


def _folder(root: Path, folder: str, task: str, rows: list[tuple], refs: dict) -> None:
    base = root / folder / task
    base.mkdir(parents=True)
    with open(base / "curves.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["method", "seed", "x_steps", "own_steps", "score"])
        w.writerows(rows)
    seeds = sorted(refs)
    payload = {
        "seeds": seeds,
        "references": {k: [refs[s][k] for s in seeds] for k in ("undelayed", "naive", "random")},
    }
    (base / "results.json").write_text(json.dumps(payload))


def _dida_rows(points: tuple[tuple[int, int, float], ...]) -> list[tuple]:
    """curves.csv rows of DIDA from (seed, own steps, score): x counts the expert's 1M."""
    return [("dida", s, 1_000_000 + k, k, v) for s, k, v in points]


REFS = {
    0: {"undelayed": 100.0, "naive": 10.0, "random": 0.0},
    1: {"undelayed": 200.0, "naive": 20.0, "random": 0.0},
    2: {"undelayed": 100.0, "naive": 0.0, "random": -100.0},
}


@pytest.fixture
def root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A DIDA folder and a 3-seed 50k A-SAC folder, with a registry of their own (the
    shipped one names today's folders), where a 200k A-SAC folder is a longer run."""
    task = "HalfCheetah-v5-d5"
    registry = {
        task: {
            "DIDA": ("halfcheetah-dida", "dida"),
            "A-SAC": ("asac-HalfCheetah-v5-50000", "a-sac"),
        }
    }
    monkeypatch.setattr(compare, "COMPARISON", registry)
    monkeypatch.setattr(compare, "EXTRA_RUNS", {task: {"A-SAC": ("asac-HalfCheetah-v5-200000",)}})
    monkeypatch.setattr(compare, "DIDA_RERUNS", {task: "halfcheetah-dida-100it"})
    dida = _dida_rows(
        (
            (0, 50_000, 50.0),
            (1, 50_000, 120.0),
            (2, 50_000, 0.0),
            (0, 100_000, 80.0),
            (1, 100_000, 180.0),
            (2, 100_000, 50.0),
        )
    )
    _folder(tmp_path, "halfcheetah-dida", task, dida, REFS)
    base = [("a-sac", s, 50_000, 50_000, v) for s, v in ((0, 10.0), (1, 20.0), (2, -80.0))]
    _folder(tmp_path, "asac-HalfCheetah-v5-50000", task, base, REFS)
    return tmp_path


def test_normalised_per_seed_and_paired_interval_by_hand(root: Path) -> None:
    data = compare.load_comparison(root)
    dida, asac = data["HalfCheetah-v5-d5"]["DIDA"], data["HalfCheetah-v5-d5"]["A-SAC"]
    assert dida.x_offset == 1_000_000 and asac.x_offset == 0
    # (score - random) / (undelayed - random), each seed with its own references
    assert dida.at(50_000) == pytest.approx({0: 0.5, 1: 0.6, 2: 0.5})
    assert asac.at(50_000) == pytest.approx({0: 0.1, 1: 0.1, 2: 0.1})
    assert asac.at(100_000) == {}  # A-SAC never reached 100k: no row, no made-up value
    d = compare.paired_difference(dida.at(50_000), asac.at(50_000))
    diffs = [0.4, 0.5, 0.4]
    mean = sum(diffs) / 3
    sd = math.sqrt(sum((x - mean) ** 2 for x in diffs) / 2)  # ddof = 1
    half = stats.t.ppf(0.975, 2) * sd / math.sqrt(3)
    assert (d["n"], d["mean"], d["std"]) == (3, pytest.approx(mean), pytest.approx(sd))
    assert (d["low"], d["high"]) == (pytest.approx(mean - half), pytest.approx(mean + half))
    assert compare._fmt_diff(d).endswith("(beyond noise, 3 paired seeds)")
    assert "no detectable difference" in compare._fmt_diff({"mean": 0.1, "low": -0.1, "high": 0.3})
    assert compare.mean_std([1.0, 3.0]) == (2.0, pytest.approx(math.sqrt(2)))
    assert math.isnan(compare.mean_std([1.0])[1])


def test_rows_budgets_and_render(root: Path) -> None:
    rows = compare.equal_budget_rows(compare.load_comparison(root))
    keys = [(r["method"], r["own_steps"]) for r in rows]
    assert keys == [("DIDA", 50_000), ("A-SAC", 50_000), ("DIDA", 100_000)]
    md = compare.equal_budget_markdown(rows)
    assert "| HalfCheetah-v5-d5 | 50,000 | A-SAC | 3 | 0.10 ± 0.00 | +0.43" in md
    out = compare.render(root)
    assert (root / "comparison.md").is_file() and (root / "comparison.json").is_file()
    assert (root / "comparison-HalfCheetah-v5-d5.png").stat().st_size > 0
    assert "DIDA − A-SAC +0.43" in out["paragraph"]
    assert "(beyond noise, 3 paired seeds)" in out["paragraph"]


def test_long_budgets_get_a_row_only_where_a_baseline_reached_them(
    root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """DIDA at 500k alone is no comparison: the 500k and 1M rows appear only once a baseline
    (here A-TRPO, 2 seeds to 1M) reached them, and pair DIDA with it where both did."""
    task = "HalfCheetah-v5-d5"
    dida = [("dida", s, 1_000_000 + k, k, 90.0) for s in (0, 1) for k in (500_000,)]
    with open(root / "halfcheetah-dida" / task / "curves.csv", "a", newline="") as fh:
        csv.writer(fh).writerows(dida)
    rows_before = compare.equal_budget_rows(compare.load_comparison(root))
    assert {r["own_steps"] for r in rows_before} == {50_000, 100_000}
    trpo = [("a-trpo", s, k, k, 40.0) for s in (0, 1) for k in (500_000, 1_000_000)]
    _folder(root, "trpo-HalfCheetah-v5-1000000", task, trpo, REFS)
    registry = {
        task: {**compare.COMPARISON[task], "A-TRPO": ("trpo-HalfCheetah-v5-1000000", "a-trpo")}
    }
    monkeypatch.setattr(compare, "COMPARISON", registry)
    rows = compare.equal_budget_rows(compare.load_comparison(root))
    keys = [(r["method"], r["own_steps"]) for r in rows if r["own_steps"] >= 500_000]
    assert keys == [("DIDA", 500_000), ("A-TRPO", 500_000), ("A-TRPO", 1_000_000)]
    at500 = next(r for r in rows if r["method"] == "A-TRPO" and r["own_steps"] == 500_000)
    # seed 0: 0.9 - 0.4, seed 1: (90 - 0) / 200 - 40 / 200 = 0.25
    assert at500["dida_minus"]["mean"] == pytest.approx((0.5 + 0.25) / 2)
    at1m = next(r for r in rows if r["own_steps"] == 1_000_000)
    assert "dida_minus" not in at1m  # DIDA never ran to 1M: no pair, and the row says so
    # 40 / 100 and 40 / 200: 0.30 ± 0.14
    assert "| 1,000,000 | A-TRPO | 2 | 0.30 ± 0.14 | DIDA not run to this budget |" in (
        compare.equal_budget_markdown(rows)
    )


def test_a_dida_rerun_is_its_own_curve_and_the_only_pairing_past_the_main_run(
    root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """DIDA's rerun to 1M (not bit-identical to the main run) is a second DIDA curve: its
    rows pair the main run with it (DIDA − rerun), every baseline row pairs with both where
    both reached the budget, and past the main run's last test (1M) the rerun is the only
    pairing. Normalised (REFS): main DIDA 50k {0.5, 0.6}; rerun 50k {0.4, 0.55}, 1M {0.9,
    0.9}; A-TRPO 50k and 1M {0.4, 0.2}."""
    task = "HalfCheetah-v5-d5"
    rerun = _dida_rows(
        ((0, 50_000, 40.0), (1, 50_000, 110.0), (0, 1_000_000, 90.0), (1, 1_000_000, 180.0))
    )
    _folder(root, "halfcheetah-dida-100it", task, rerun, {0: REFS[0], 1: REFS[1]})
    trpo = [("a-trpo", s, k, k, 40.0) for s in (0, 1) for k in (50_000, 1_000_000)]
    _folder(root, "trpo-HalfCheetah-v5-1000000", task, trpo, {0: REFS[0], 1: REFS[1]})
    registry = {
        task: {**compare.COMPARISON[task], "A-TRPO": ("trpo-HalfCheetah-v5-1000000", "a-trpo")}
    }
    monkeypatch.setattr(compare, "COMPARISON", registry)
    data = compare.load_comparison(root)
    assert list(data[task]) == ["DIDA", compare.RERUN_LABEL, "A-SAC", "A-TRPO"]
    assert data[task][compare.RERUN_LABEL].x_offset == 1_000_000
    rows = {(r["method"], r["own_steps"]): r for r in compare.equal_budget_rows(data)}
    # the rerun's own row: DIDA − rerun on seeds 0, 1 = 0.1, 0.05
    assert rows[(compare.RERUN_LABEL, 50_000)]["dida_minus"]["mean"] == pytest.approx(0.075)
    at50 = rows[("A-TRPO", 50_000)]
    assert at50["dida_minus"]["mean"] == pytest.approx((0.1 + 0.4) / 2)
    assert at50["rerun_minus"]["mean"] == pytest.approx((0.0 + 0.35) / 2)
    at1m = rows[("A-TRPO", 1_000_000)]
    assert "dida_minus" not in at1m and "note" not in at1m
    assert at1m["rerun_minus"]["mean"] == pytest.approx((0.5 + 0.7) / 2)
    assert rows[(compare.RERUN_LABEL, 1_000_000)]["note"] == "DIDA not run to this budget"
    md = compare.equal_budget_markdown(list(rows.values()))
    assert "| 1,000,000 | A-TRPO | 2 | 0.30 ± 0.14 | rerun: +0.60 [" in md
    # t(0.975, 1) = 12.706: main 0.25 ± 12.706 * 0.15, rerun 0.175 ± 12.706 * 0.175
    assert (
        "| 0.30 ± 0.14 | +0.25 [-1.66, +2.16] (no detectable difference, 2 paired seeds); "
        "rerun: +0.18 [-2.05, +2.40] (no detectable difference, 2 paired seeds) |"
    ) in md
    # the README's summary pairs with the main run only, never with the rerun as a baseline
    payload = {"equal_budget": list(rows.values())}
    assert compare.RERUN_LABEL not in compare.summary_paragraph(payload)


def test_first_reach_per_seed_by_hand(root: Path) -> None:
    """DIDA normalised: 50k {0.5, 0.6, 0.5}, 100k {0.8, 0.9, 0.75}; A-SAC 0.1 at 50k only."""
    assert compare.first_reach({10: 0.2, 20: 0.5, 30: 0.4}, 0.5) == 20  # ">=", first crossing
    assert compare.first_reach({10: 0.2, 20: 0.49}, 0.5) is None
    rows = {r["method"]: r for r in compare.reach_rows(compare.load_comparison(root))}
    dida, asac = rows["DIDA"], rows["A-SAC"]
    assert dida["reach"]["0.5"] == {0: 50_000, 1: 50_000, 2: 50_000}
    assert dida["reach"]["0.9"] == {0: None, 1: 100_000, 2: None}
    assert (dida["test_every"], dida["expert_steps"]) == (50_000, 1_000_000)
    assert asac["reach"]["0.5"] == {0: None, 1: None, 2: None}
    md = compare.reach_markdown([dida, asac])
    assert (
        "| DIDA | 3 | 50,000 | 50,000, 50,000, 50,000 (3 of 3) | >100,000, 100,000, >100,000 (1 of 3) | 1,000,000 |"
        in md
    )
    assert "| A-SAC | 3 | 50,000 | >50,000, >50,000, >50,000 (0 of 3) |" in md
    assert "| none |" in md  # a baseline has no expert's steps to add


def test_coverage_counts_missing_seeds_and_steps_by_hand(
    root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A-SAC has 3 seeds at 50k against a 100k target: 3 x 50k missing, at 50 steps per
    CPU-second 150,000 / 50 / 3600 = 0.83 CPU-hours; M-SAC never ran: 3 x 100k, and it is
    a row (a gap is stated, not left out)."""
    task = "HalfCheetah-v5-d5"
    monkeypatch.setattr(compare, "TARGET_STEPS", {task: {"A-SAC": 100_000, "M-SAC": 100_000}})
    rows = compare.coverage_rows(compare.load_comparison(root), {"sac": 50.0, "trpo": 1e3})
    asac, msac = rows
    assert asac["reached"] == {0: 50_000, 1: 50_000, 2: 50_000}
    assert (asac["seeds_at_target"], asac["missing_steps"]) == (0, 150_000)
    assert asac["missing_cpu_hours"] == pytest.approx(150_000 / 50 / 3600)
    assert (msac["reached"], msac["missing_steps"]) == ({}, 300_000)
    md = compare.coverage_markdown(rows)
    assert (
        "| A-SAC | seed 0: 50,000, seed 1: 50,000, seed 2: 50,000 | 100,000 | 0 | 150,000 | 0.8 |"
        in md
    )
    assert "| M-SAC | not run | 100,000 | 0 | 300,000 | 1.7 |  |" in md


def test_a_longer_run_replaces_its_seeds_and_the_row_names_both_folders(root: Path) -> None:
    """The 200k A-SAC run of seed 0 replaces seed 0 of the 3-seed 50k folder: the 50k row
    keeps 3 seeds (seed 0 read from the longer run), the 200k row has that seed alone, and
    each row names the folders its seeds came from."""
    task = "HalfCheetah-v5-d5"
    longer = [("a-sac", 0, k, k, v) for k, v in ((50_000, 30.0), (200_000, 70.0))]
    _folder(root, "asac-HalfCheetah-v5-200000", task, longer, {0: REFS[0]})
    asac = compare.load_comparison(root)[task]["A-SAC"]
    # seed 0 from the longer run (30 -> 0.3), seeds 1 and 2 from the 50k folder (0.1 each)
    assert asac.at(50_000) == pytest.approx({0: 0.3, 1: 0.1, 2: 0.1})
    assert asac.at(200_000) == pytest.approx({0: 0.7})
    rows = {
        r["own_steps"]: r
        for r in compare.equal_budget_rows(compare.load_comparison(root))
        if r["method"] == "A-SAC"
    }
    assert rows[50_000]["folder"] == "asac-HalfCheetah-v5-200000/ + asac-HalfCheetah-v5-50000/"
    assert rows[200_000]["folder"] == "asac-HalfCheetah-v5-200000/"
    assert rows[200_000]["seeds"] == [0]
    other = compare.Curves("x", "m-sac", {0: {1: 0.0}}, {0: REFS[0]}, 0)
    with pytest.raises(ValueError, match="not another run"):
        asac.merged_with(other)


def test_an_extra_run_adds_a_new_seed_however_far_but_never_shortens_one(root: Path) -> None:
    """Walker2d's M-SAC case: seeds 0-2 reach 50k in the registry's folder, seed 3 arrives
    in its own folder having reached only 20k. It is added (the 50k row keeps 3 seeds, and
    the seed's own 20k test is there); a folder whose seed 0 stops at 20k is refused, since
    it would replace seed 0's 50k curve with a shorter one."""
    task = "HalfCheetah-v5-d5"
    refs3 = {3: {"undelayed": 100.0, "naive": 0.0, "random": 0.0}}
    _folder(root, "asac-HalfCheetah-v5-200000", task, [("a-sac", 3, 20_000, 20_000, 40.0)], refs3)
    asac = compare.load_comparison(root)[task]["A-SAC"]
    assert asac.reached() == {0: 50_000, 1: 50_000, 2: 50_000, 3: 20_000}
    assert asac.at(50_000) == pytest.approx({0: 0.1, 1: 0.1, 2: 0.1})
    assert asac.at(20_000) == pytest.approx({3: 0.4})
    short = compare.Curves("short", "a-sac", {0: {20_000: 1.0}}, {0: REFS[0]}, 0)
    with pytest.raises(ValueError, match="stops sooner .* seed\\(s\\) 0"):
        asac.merged_with(short)


def test_a_longer_rerun_that_repeats_a_seed_exactly_keeps_its_finer_tests() -> None:
    """TRPO's case: the 200k run tests every 25k, its 1M rerun every 50k. Seed 0 repeats
    exactly at the shared 50k test, so it keeps the 25k test as well and names both
    folders; seed 1 differs at 50k and seed 2 shares no test, so each is replaced whole
    by the longer run (one curve never mixes two runs that disagree)."""
    refs = {s: REFS[0] for s in (0, 1, 2)}
    short = compare.Curves(
        "trpo-200k",
        "a-trpo",
        {0: {25_000: 1.0, 50_000: 2.0}, 1: {25_000: 1.0, 50_000: 2.0}, 2: {25_000: 1.0}},
        refs,
        0,
    )
    longer = compare.Curves(
        "trpo-1M",
        "a-trpo",
        {s: {50_000: 2.0 + 0.5 * (s == 1), 100_000: 3.0} for s in (0, 1, 2)},
        refs,
        0,
    )
    m = short.merged_with(longer)
    assert m.scores[0] == {25_000: 1.0, 50_000: 2.0, 100_000: 3.0}
    assert m.scores[1] == {50_000: 2.5, 100_000: 3.0}
    assert m.scores[2] == {50_000: 2.0, 100_000: 3.0}
    assert m.reached() == {0: 100_000, 1: 100_000, 2: 100_000}
    assert m.at(25_000) == pytest.approx({0: 0.01})
    assert m.folders([0]) == "trpo-1M/ + trpo-200k/"
    assert m.folders([1, 2]) == "trpo-1M/"
    assert m.folders([0, 1, 2]) == "trpo-1M/ + trpo-200k/"


def test_the_test_spacing_names_the_finest_gap_that_recurs() -> None:
    """A 200k run's tests every 25k merged with its 1M rerun's every 50k: the table says
    "25,000 to 50,000", not only the usual 50,000 beside a crossing at 25,000; a lone
    off-grid gap (a run's last test) does not count."""
    refs = {0: REFS[0]}
    steps = [25_000, 50_000, 75_000, 100_000, 150_000, 200_000, 250_000, 300_000, 301_472]
    c = compare.Curves("t", "a-trpo", {0: {k: 50.0 for k in steps}}, refs, 0)
    (row,) = compare.reach_rows({"Swimmer-v5-d5": {"A-TRPO": c}})
    # gaps: 25k x 3, 50k x 4, 1,472 x 1 -> usual (most common) 50k, finest recurring 25k
    assert (row["test_every"], row["test_every_finest"]) == (50_000, 25_000)
    assert "| A-TRPO | 1 | 25,000 to 50,000 | 25,000 (1 of 1) |" in compare.reach_markdown([row])
    even = compare.Curves(
        "t", "a-trpo", {0: {k: 50.0 for k in (50_000, 100_000, 101_472)}}, refs, 0
    )
    (row,) = compare.reach_rows({"Swimmer-v5-d5": {"A-TRPO": even}})
    assert (row["test_every"], row["test_every_finest"]) == (50_000, 50_000)
    assert "| A-TRPO | 1 | 50,000 | 50,000 (1 of 1) |" in compare.reach_markdown([row])


def test_the_figure_draws_a_stretch_per_set_of_seeds_never_a_jumping_mean() -> None:
    """TRPO's case: 5 seeds to 50k, 3 of them on to 1M. The first stretch has all 5 seeds
    up to 50k, the second the 3 that ran on, from 50k (continuous) to 1M."""
    refs = {s: REFS[0] for s in range(5)}
    scores = {s: {25_000: 1.0, 50_000: 2.0} | ({1_000_000: 3.0} if s < 3 else {}) for s in range(5)}
    c = compare.Curves("t", "a-trpo", scores, refs, 0)
    assert compare._segments(c) == [
        ([0, 1, 2, 3, 4], [25_000, 50_000]),
        ([0, 1, 2], [50_000, 1_000_000]),
    ]
    same = compare.Curves("t", "a-trpo", {s: {25_000: 1.0} for s in range(3)}, refs, 0)
    assert compare._segments(same) == [([0, 1, 2], [25_000])]


def test_msac_joins_the_delay_sweep_at_asacs_budget() -> None:
    assert compare.DELAY_BUDGETS["M-SAC"] == compare.DELAY_BUDGETS["A-SAC"] == 20_000
    assert compare.delay_sources(10)["M-SAC"] == ("pendulum-delays-msac", "m-sac")
    assert compare.delay_sources(5)["M-SAC"] == ("pendulum-dida", "m-sac")


def test_variants_summary_pairs_each_variant_with_todays_dida(tmp_path: Path) -> None:
    task, budget = "Swimmer-v5-d5", 200_000
    today = [("dida", s, budget, budget, v) for s, v in ((0, 50.0), (1, 100.0), (2, 0.0))]
    belief = [("dida", s, budget, budget, v) for s, v in ((0, 60.0), (1, 100.0), (2, 0.0))]
    _folder(tmp_path, "swimmer-dida", task, today, REFS)
    _folder(tmp_path, "swimmer-belief-20it", task, belief, REFS)
    rows = compare.variant_rows(tmp_path)
    assert [r["variant"] for r in rows] == ["mse (today's DIDA)", "belief (c)"]
    # normalised: today 0.5, 0.5, 0.5; belief 0.6, 0.5, 0.5 -> differences 0.1, 0, 0
    assert rows[1]["minus_today"]["mean"] == pytest.approx(0.1 / 3)
    text = compare.variants_summary(rows)
    assert text.startswith("**Swimmer-v5** at 200k own steps (today's DIDA 0.50 ± 0.00, 3 seeds)")
    assert "belief (c) 0.53 ± 0.06 (3 seeds), variant − today's DIDA +0.03 [" in text
    assert text.endswith("(no detectable difference, 3 paired seeds).")


def test_variants_are_also_paired_with_the_studys_best(tmp_path: Path) -> None:
    """Every variant but the study's best (highest mean; here belief, although rollout has
    the higher seed 0) is paired with the best as well as with today's DIDA."""
    task, budget = "HalfCheetah-v5-d5", 200_000

    def runs(*vals: float) -> list[tuple]:
        return [("dida", s, budget, budget, v) for s, v in enumerate(vals)]

    # normalised with REFS: today 0.5, 0.5, 0.5; belief 0.6, 0.6, 0.6; rollout 0.7, 0.4, 0.5
    _folder(tmp_path, "halfcheetah-dida", task, runs(50.0, 100.0, 0.0), REFS)
    _folder(tmp_path, "hc-belief-20it", task, runs(60.0, 120.0, 20.0), REFS)
    _folder(tmp_path, "hc-rollout-20it", task, runs(70.0, 80.0, 0.0), REFS)
    rows = compare.variant_rows(tmp_path)
    assert [r["variant"] for r in rows] == ["mse (today's DIDA)", "belief (c)", "rollout (e)"]
    assert "minus_best" not in rows[1]
    assert rows[2]["best"] == "belief (c)"
    d = rows[2]["minus_best"]
    assert (d["n"], d["mean"]) == (3, pytest.approx(-0.2 / 3))
    assert rows[2]["minus_today"]["mean"] == pytest.approx(0.1 / 3)
    md = compare.variants_markdown(rows)
    assert "| rollout (e) | 3 | 0.53 ± 0.15 | +0.03 [" in md
    assert "| vs belief (c): -0.07 [" in md
    assert compare.variants_summary(rows).endswith("; highest mean of the variants: belief (c).")


def test_long_study_rows_and_summary_are_per_budget(tmp_path: Path) -> None:
    """The 500k study pairs belief with today's DIDA at 500k, in its own summary sentence
    after the 200k one; the expert-speed folders are variants, never main runs."""
    task = "HalfCheetah-v5-d5"
    rows = [
        ("dida", s, k, k, v) for k in (200_000, 500_000) for s, v in enumerate((50.0, 100.0, 0.0))
    ]
    _folder(tmp_path, "halfcheetah-dida", task, rows, REFS)
    _folder(tmp_path, "hc-belief-20it", task, [r for r in rows if r[2] == 200_000], REFS)
    long = [("dida", s, 500_000, 500_000, v) for s, v in enumerate((70.0, 120.0, 60.0))]
    _folder(tmp_path, "hc-belief-50it", task, long, REFS)
    got = compare.variant_rows(tmp_path)
    assert [(r["variant"], r["budget"]) for r in got] == [
        ("mse (today's DIDA)", 200_000),
        ("belief (c)", 200_000),
        ("mse (today's DIDA)", 500_000),
        ("belief (c)", 500_000),
    ]
    assert got[3]["minus_today"]["mean"] == pytest.approx(0.2)
    text = compare.variants_summary(got)
    assert text.index("at 200k own steps") < text.index("**HalfCheetah-v5** at 500k own steps")
    for experts in compare.EXPERT_SPEED.values():
        assert set(experts.values()) <= set(compare.VARIANTS.values())
    assert "belief (c) at 500k, HalfCheetah" in compare.VARIANTS


def test_expert_speed_rows_normalise_each_run_by_its_own_expert(tmp_path: Path) -> None:
    """Variant (d): each run normalised against its own expert, the absolute returns and
    the normalised scores both paired with the first expert's run at the same budget."""
    task, budget = "HalfCheetah-v5-d5", 200_000
    sac, tqc, _ = compare.EXPERT_SPEED[task, budget].values()
    fast = {s: {**r, "undelayed": 2 * r["undelayed"]} for s, r in REFS.items()}

    def runs(*vals: float) -> list[tuple]:
        return [("dida", s, budget, budget, v) for s, v in enumerate(vals)]

    _folder(tmp_path, sac, task, runs(50.0, 100.0, 0.0), REFS)  # normalised 0.5 each
    _folder(tmp_path, tqc, task, runs(60.0, 120.0, 50.0), fast)  # 0.3, 0.3, 0.5
    rows = compare.expert_speed_rows(tmp_path)
    assert [r["folder"] for r in rows] == [sac, tqc]
    assert rows[1]["normalised"] == pytest.approx({0: 0.3, 1: 0.3, 2: 0.5})
    assert rows[1]["minus_first_return"]["mean"] == pytest.approx(80.0 / 3)
    assert rows[1]["minus_first_normalised"]["mean"] == pytest.approx(-0.4 / 3)
    md = compare.expert_speed_markdown(rows)
    assert "| HalfCheetah-v5-d5 | 200,000 | 3 | 267 | 77 ± 38 | 0.37 ± 0.12 | +27 [" in md
    # a longer budget's rows pair with that budget's first expert, never across budgets
    long = 500_000
    sac5, tqc5, _ = compare.EXPERT_SPEED[task, long].values()
    _folder(tmp_path, sac5, task, [("dida", s, long, long, 100.0) for s in range(3)], REFS)
    _folder(tmp_path, tqc5, task, [("dida", s, long, long, 100.0) for s in range(3)], fast)
    rows = compare.expert_speed_rows(tmp_path)
    assert [(r["folder"], r["budget"]) for r in rows][2:] == [(sac5, long), (tqc5, long)]
    assert rows[3]["minus_first_return"]["mean"] == pytest.approx(0.0)


def test_delay_rows_pair_each_baseline_with_dida(tmp_path: Path) -> None:
    steps = compare.DELAY_BUDGET
    rows = [("dida", s, steps, steps, v) for s, v in ((0, 90.0), (1, 180.0), (2, 80.0))]
    rows += [("a-trpo", s, steps, steps, v) for s, v in ((0, 10.0), (1, 20.0), (2, -80.0))]
    _folder(tmp_path, "pendulum-delays", "Pendulum-v1-d10", rows, REFS)
    got = compare.delay_rows(tmp_path)
    assert [r["method"] for r in got] == ["DIDA", "A-TRPO"]
    # normalised DIDA 0.9, 0.9, 0.9 and A-TRPO 0.1, 0.1, 0.1: every paired difference is 0.8
    d = got[1]["dida_minus"]
    assert (d["n"], d["mean"], d["std"]) == (3, pytest.approx(0.8), pytest.approx(0.0, abs=1e-12))
    md = compare.delay_markdown(got)
    assert "| 10 | A-TRPO | 100,000 | 3 | -16.7 ± 55.1 | 0.10 ± 0.00 | +0.80 [" in md


def test_delay_rows_read_each_method_at_its_own_budget(tmp_path: Path) -> None:
    """A-SAC converges by ~20k steps on Pendulum and its sweep ran to 20k: its row is read
    there (and says so), DIDA's at 100k, paired by seed."""
    dida = compare.DELAY_BUDGETS["DIDA"]
    asac = compare.DELAY_BUDGETS["A-SAC"]
    assert (dida, asac) == (100_000, 20_000)
    rows = [("dida", s, dida, dida, v) for s, v in ((0, 90.0), (1, 180.0), (2, 80.0))]
    _folder(tmp_path, "pendulum-delays", "Pendulum-v1-d2", rows, REFS)
    # A-SAC has a later point too (40k), which the table must not read
    asac_rows = [("a-sac", s, asac, asac, v) for s, v in ((0, 50.0), (1, 100.0), (2, 0.0))]
    asac_rows += [("a-sac", s, 40_000, 40_000, 0.0) for s in range(3)]
    _folder(tmp_path, "pendulum-delays-asac", "Pendulum-v1-d2", asac_rows, REFS)
    got = compare.delay_rows(tmp_path)
    assert [(r["method"], r["steps"]) for r in got] == [("DIDA", dida), ("A-SAC", asac)]
    # normalised DIDA 0.9 each, A-SAC 0.5 each: every paired difference is 0.4
    assert got[1]["dida_minus"]["mean"] == pytest.approx(0.4)
    md = compare.delay_markdown(got)
    assert "| 2 | A-SAC | 20,000 | 3 | 50.0 ± 50.0 | 0.50 ± 0.00 | +0.40 [" in md
    assert "| 2 | DIDA | 100,000 | 3 |" in md


def test_summary_states_the_last_budget_with_an_interval_and_a_longer_single_seed() -> None:
    """A baseline with 3 seeds at 50k and 1 seed at 200k: the paragraph gives the 50k verdict
    with its interval and the 200k one as a single seed, never the latter alone."""
    task = "HalfCheetah-v5-d5"

    def row(method: str, steps: int, vals: dict[int, float]) -> dict:
        r: dict = {"task": task, "method": method, "own_steps": steps}
        r |= {"seeds": sorted(vals), "normalised": vals}
        return r

    dida = {0: 0.3, 1: 0.35, 2: 0.25}
    rows = [row("DIDA", 50_000, dida), row("DIDA", 200_000, {0: 0.4, 1: 0.42, 2: 0.41})]
    a50 = row("A-SAC", 50_000, {0: 0.0, 1: 0.05, 2: 0.01})
    a50["dida_minus"] = compare.paired_difference(dida, a50["normalised"])
    a200 = row("A-SAC", 200_000, {0: 0.1})
    a200["dida_minus"] = compare.paired_difference(rows[1]["normalised"], {0: 0.1})
    text = compare.summary_paragraph({"equal_budget": [*rows, a50, a200]})
    assert "A-SAC 0.02 ± 0.03 (3 seeds) against DIDA 0.30 ± 0.05 (3 seeds) at 50k" in text
    assert "(beyond noise, 3 paired seeds); A-SAC 0.10 (1 seed) against DIDA 0.41" in text
    assert text.endswith("at 200k own steps, DIDA − A-SAC +0.30 (1 seed, no interval).")
