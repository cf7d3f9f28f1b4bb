"""The renderers of the published blocks: one function per block, registered by name in
:data:`fxdelay.reports.publish.BLOCKS`.

Each takes the committed results (:class:`fxdelay.reports.publish.Results`, reading
``docs/results/``) and returns Markdown. Conventions (:mod:`fxdelay.reports.wording`):
intervals print as ``estimate [low, high]``, a comparison's words come from its
interval, a spread over seeds is the sample std (ddof = 1), one seed says "1 seed".
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from fxdelay.common.markdown import md_table
from fxdelay.reports.wording import (
    STD_NOTE,
    ci_text,
    interval,
    p_text,
    paired_t_interval,
    seeds_text,
    verdict,
)

if TYPE_CHECKING:  # pragma: no cover
    from fxdelay.backtest.uncertainty import Interval
    from fxdelay.reports.publish import Results

TRADING = "trading_2019"
DECOMPOSITION = f"{TRADING}/decomposition_5seeds.csv"
STATS = f"{TRADING}/stats_5seeds.csv"
LATENCY = f"{TRADING}/latency.csv"
SPREADS = (f"{TRADING}/spreads_retrained.csv", f"{TRADING}/spreads_replayed.csv")

_CI = re.compile(r"^\s*([+-]?[\d.]+) \[([+-]?[\d.]+), ([+-]?[\d.]+)\]\s*$")

# decomposition column -> (label, (minuend, subtrahend) in the stats file)
POLICIES = {
    "expert": ("expert, 0 s", "expert"),
    "naive": ("expert naive, 10 s", "naive"),
    "imitator0": ("imitator@0 s, naive 10 s", "imitator0"),
    "dida": ("DIDA, 10 s", "dida"),
}
TERMS = {
    "delay_cost": ("(a) delay cost", ("expert", "naive")),
    "imitation_effect": ("(b) imitation effect", ("imitator0", "naive")),
    "adaptation_effect": ("(c) delay adaptation", ("dida", "imitator0")),
    "dida_minus_naive": ("DIDA − naive", ("dida", "naive")),
    "dida_minus_expert": ("DIDA − expert", ("dida", "expert")),
}


def _parse_ci(cell: str, p: float = float("nan")) -> Interval:
    m = _CI.match(str(cell))
    if not m:
        raise ValueError(f"{cell!r} is not 'estimate [low, high]'")
    estimate, low, high = (float(g) for g in m.groups())
    return interval(estimate, low, high, p)


class _Decomposition:
    """The five-seed decomposition: every policy's and term's interval per seed and for
    the seed-mean policy, and the exact per-seed estimates from the stats file."""

    def __init__(self, results: Results) -> None:
        d = results.csv(DECOMPOSITION)
        d["seed"] = d["seed"].astype(str)
        d = d[d["seed"] != "mean ± std"].set_index("seed")
        self.seeds = [s for s in d.index if s != "mean"]
        stats = results.csv(STATS).set_index("policy")["Return [%]"]
        self.ret = {(k, s): float(stats[f"{k}_seed{s}"]) for k in POLICIES for s in self.seeds}
        self.reference = {k: float(stats[k]) for k in ("short", "long", "flat") if k in stats}
        self.iv = {}
        for col in (*POLICIES, *TERMS):
            for s in [*self.seeds, "mean"]:
                p = d.loc[s, f"{col} p"] if f"{col} p" in d.columns else float("nan")
                self.iv[(col, s)] = _parse_ci(d.loc[s, col], float(p))

    def per_seed(self, col: str) -> list[float]:
        if col in POLICIES:
            return [self.ret[(col, s)] for s in self.seeds]
        a, b = TERMS[col][1]
        return [self.ret[(a, s)] - self.ret[(b, s)] for s in self.seeds]


def trading_decomposition(results: Results) -> str:
    """The full per-seed table of statistics.md."""
    dec = _Decomposition(results)
    cols = [*POLICIES, "delay_cost", "imitation_effect", "adaptation_effect", "dida_minus_naive"]
    header = ["seed"] + [POLICIES[c][0] if c in POLICIES else TERMS[c][0] for c in cols]
    rows = []
    for s in [*dec.seeds, "mean"]:
        label = "seed-mean policy" if s == "mean" else s
        rows.append([label] + [ci_text(dec.iv[(c, s)], p=c in TERMS) for c in cols])
    n = len(dec.seeds)
    rows.append([f"mean ± std over {n} seeds"] + [seeds_text(dec.per_seed(c)) for c in cols])
    return (
        md_table(header, rows)
        + f"\n\n{STD_NOTE}; intervals are 95 % day-block bootstrap intervals."
    )


def trading_headline(results: Results) -> str:
    """The README's results: the seed-mean policies and the terms that answer the question."""
    dec = _Decomposition(results)
    n = len(dec.seeds)
    rows = [
        [POLICIES[c][0], ci_text(dec.iv[(c, "mean")]), seeds_text(dec.per_seed(c))]
        for c in ("expert", "naive", "dida")
    ]
    for c in ("delay_cost", "adaptation_effect", "dida_minus_naive"):
        rows.append([TERMS[c][0], verdict(dec.iv[(c, "mean")]), seeds_text(dec.per_seed(c))])
    head = ["2019, % of the invested amount", "seed-mean policy [95 % interval]", f"over {n} seeds"]
    return md_table(head, rows) + (
        f"\n\n{STD_NOTE}. From `docs/results/{DECOMPOSITION}`: DIDA with the boosted "
        "imitator, the default before issue 18 (its README)."
    )


def trading_findings(results: Results) -> str:
    """What the decomposition says, in words chosen by its intervals."""
    dec = _Decomposition(results)
    n = len(dec.seeds)

    def alone(col: str) -> int:
        return sum(dec.iv[(col, s)].excludes_zero for s in dec.seeds)

    below = sum(x < 0 for x in dec.per_seed("dida_minus_naive"))
    out = [
        f"- (a) What the 10-s delay costs the expert: {verdict(dec.iv[('delay_cost', 'mean')])} "
        f"(p = {p_text(dec.iv[('delay_cost', 'mean')].p_value)}; its interval excludes 0 on "
        f"{alone('delay_cost')} of {n} seeds on their own).",
        f"- (b) Imitation alone (the 0-s imitator replayed under the delay, minus the naive "
        f"expert): {verdict(dec.iv[('imitation_effect', 'mean')])}.",
        f"- (c) Latency won back by training under the delay (DIDA minus that imitator): "
        f"{verdict(dec.iv[('adaptation_effect', 'mean')])}.",
        f"- DIDA − naive expert: {verdict(dec.iv[('dida_minus_naive', 'mean')])}; DIDA's point "
        f"estimate is below the naive expert's on {below} of {n} seeds.",
        f"- DIDA − expert without delay: {verdict(dec.iv[('dida_minus_expert', 'mean')])}.",
    ]
    if dec.reference:
        ref = ", ".join(f"always {k} {v:+.2f} %" for k, v in dec.reference.items())
        out.append(f"- References (one run each, no interval in the file): {ref}.")
    return "\n".join(out)


def trading_latency(results: Results) -> str:
    """The cost-of-latency curve: naive expert and DIDA per delay, seed-mean policies."""
    d = results.csv(LATENCY)
    d["seed"] = d["seed"].astype(str)
    seeds = sorted(s for s in d["seed"].unique() if s != "mean")
    m = d[d["seed"] == "mean"].sort_values("delay_s")
    rows = []
    for r in m.itertuples(index=False):
        rows.append(
            [
                f"{r.delay_s:g} s",
                ci_text(interval(r.naive_return_pct, r.naive_ci_low, r.naive_ci_high)),
                ci_text(interval(r.dida_return_pct, r.dida_ci_low, r.dida_ci_high)),
                verdict(
                    interval(
                        r.dida_minus_naive,
                        r.dida_minus_naive_ci_low,
                        r.dida_minus_naive_ci_high,
                        r.dida_minus_naive_p,
                    )
                ),
            ]
        )
    head = ["delay", "expert naive (0 s: the expert)", "DIDA", "DIDA − naive"]
    note = (
        f"Seed-mean policies of seeds {' '.join(seeds)}, 2019, % of the invested amount, "
        "95 % day-block bootstrap intervals; DIDA ran its full iterations at every delay."
    )
    return md_table(head, rows) + "\n\n" + note


def trading_spreads(results: Results) -> str:
    """Returns per spread: retrained per spread, and the 0.1-pip policies replayed."""
    rows = []
    for rel in SPREADS:
        d = results.csv(rel)
        d["seed"] = d["seed"].astype(str)
        m = d[d["seed"] == "mean"]
        for (spread, mode), g in m.groupby(["spread_pips", "mode"], sort=True):
            by = {r.policy: r for r in g.itertuples(index=False)}

            def cell(name: str, by: dict = by) -> str:
                if name not in by:
                    return "—"
                r = by[name]
                iv = interval(r.estimate, r.ci_low, r.ci_high, r.p_value)
                return verdict(iv) if name.startswith("dida_minus") else ci_text(iv)

            rows.append(
                [
                    f"{spread:g} pip",
                    mode,
                    cell("expert"),
                    cell("naive"),
                    cell("dida"),
                    cell("dida_minus_naive"),
                ]
            )
    head = ["spread", "policies", "expert, 0 s", "expert naive, 10 s", "DIDA, 10 s", "DIDA − naive"]
    return md_table(head, rows) + (
        "\n\nSeed-mean policies (seeds 0 1), 2019, % of the invested amount, 95 % day-block "
        "bootstrap intervals. *retrained*: experts and DIDA trained at that spread; "
        "*replayed*: the 0.1-pip policies at the higher cost."
    )


# --- the FQI search ---------------------------------------------------------------


def fqi_search_findings(results: Results) -> str:
    """The search's choice and what it rests on, from its per-iteration scores."""
    s = results.csv("fqi_search/scores.csv")
    k = 4
    base = s[(s["gamma"] == 0.9) & (s["max_depth"] == 4) & (s["min_child_weight"] == 2000)]

    def plateau(g: pd.DataFrame) -> pd.Series:
        """Per seed: mean of iterations k-2..k (the search's score)."""
        g = g[(g["iteration"] >= k - 2) & (g["iteration"] <= k)]
        return g.groupby("seed")["validation_return_pct"].mean()

    def best(g: pd.DataFrame) -> pd.Series:
        return g[g["iteration"] <= k].groupby("seed")["validation_return_pct"].max()

    ret = base[base["state"] == "returns"]
    lags60 = base[(base["state"] == "lags") & (base["window"] == 60)]
    both = base[base["state"] == "lags+returns"]
    pr, pl = plateau(ret), plateau(both)
    windows = []
    for w in sorted(base["window"].unique(), reverse=True):
        p = plateau(base[(base["state"] == "lags") & (base["window"] == w)])
        if len(p):
            windows.append(f"{w}: {seeds_text(p.values, 1)}")
    first = ret[ret["seed"] == 0].drop_duplicates("iteration").sort_values("iteration")
    br, bl = best(ret), best(lags60)
    out = [
        f'- Chosen: state "returns", {k} FQI iterations, plateau score (mean of iterations '
        f"{k - 2}-{k} on 2018) {seeds_text(pr.values)} % over seeds "
        f"{', '.join(map(str, pr.index))} ({STD_NOTE}).",
        f"- Per seed: returns {' / '.join(f'{v:+.2f}' for v in pr.values)} (seeds "
        f'{" / ".join(map(str, pr.index))}); "lags+returns" '
        f"{' / '.join(f'{v:+.2f}' for v in pl.values)} (seed {' / '.join(map(str, pl.index))} only).",
        f"- With the raw lags as the state, the window matters (plateau score by window): "
        f"{'; '.join(windows)}.",
        f'- With "returns" the 2018 score falls as FQI iterations are added (seed 0, '
        f"iterations 1-{int(first['iteration'].max())}: "
        f"{', '.join(f'{v:+.2f}' for v in first['validation_return_pct'])}), so fewer are better.",
        f"- The best of the first {k} iterations on 2018 (what the pipeline keeps), seeds "
        f"{' / '.join(map(str, br.index))}: returns {' / '.join(f'{v:+.2f}' for v in br.values)} %, "
        f"60 raw lags {' / '.join(f'{v:+.2f}' for v in bl.values)} %.",
    ]
    return "\n".join(out)


# --- control ----------------------------------------------------------------------

_METHOD = {
    "dida": "DIDA",
    "a-sac": "A-SAC",
    "m-sac": "M-SAC",
    "a-trpo": "A-TRPO",
    "m-trpo": "M-TRPO",
}


#: The delay of the at-scale control tables (the paper's MuJoCo delay); the Pendulum delay
#: sweep's other delays have their own block (``control.delays``).
CONTROL_DELAY = 5.0


def _control(results: Results) -> pd.DataFrame:
    """Every sweep folder's summary rows at :data:`CONTROL_DELAY`. Rows at other delays are
    left out: pooled with delay 5 they would count one seed once per delay and pair a
    delay-0 run with a delay-5 one."""
    frames = []
    for f in results.glob("control/*/summary.csv"):
        d = pd.read_csv(f)
        d["folder"] = f.parent.name
        frames.append(d)
    if not frames:
        from fxdelay.reports.publish import PublishError

        raise PublishError(f"no control/*/summary.csv under {results.root}")
    d = pd.concat(frames, ignore_index=True)
    d = d[d["delay"] == CONTROL_DELAY].reset_index(drop=True)
    d["naive_normalised"] = (d["expert_naive"] - d["random"]) / (
        d["expert_undelayed"] - d["random"]
    )
    return d


def _main_dida(d: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Per task, DIDA's main run: the folder :data:`fxdelay.control.compare.MAIN_DIDA` names
    (variants of the imitation step are never the main run), else the most seeds, then the
    fewest steps, then the plainest folder name."""
    from fxdelay.control.compare import MAIN_DIDA

    out = {}
    for env, g in d[d["method"] == "dida"].groupby("env"):
        keys = g.groupby("folder").agg(n=("seed", "size"), steps=("env_steps", "max"))
        keys["len"] = [len(f) for f in keys.index]
        folder = keys.sort_values(["n", "steps", "len"], ascending=[False, True, True]).index[0]
        if MAIN_DIDA.get(env) in keys.index:
            folder = MAIN_DIDA[env]
        out[env] = g[g["folder"] == folder].sort_values("seed")
    return out


def _steps(n: float) -> str:
    n = int(n)
    return f"{n // 1000}k" if n % 1_000_000 else f"{n // 1_000_000}M"


def control_table(results: Results) -> str:
    """The at-scale table: every sweep folder's summary, ddof = 1, baselines' budgets."""
    d = _control(results)
    dida = _main_dida(d)
    rows, keys = [], []
    from fxdelay.control.compare import VARIANTS

    variant = {folder: label for label, folder in VARIANTS.items()}
    for (env, method, steps, folder), g in d.groupby(["env", "method", "env_steps", "folder"]):
        name = _METHOD.get(method, method.upper())
        if folder in variant:
            name += f", imitation variant: {variant[folder]}"
        if method != "dida" and env in dida:
            own = int(dida[env]["env_steps"].max())
            if steps < own:
                name += f" ({_steps(steps)}-step budget against DIDA's {_steps(own)}: not a like-for-like comparison)"
        n = len(g)
        rows.append(
            [
                env,
                name,
                f"{int(steps):,}",
                n,
                seeds_text(g.expert_undelayed, 1, sign=False),
                seeds_text(g.expert_naive, 1, sign=False),
                seeds_text(g.random, 1, sign=False),
                seeds_text(g.final, 1, sign=False),
                seeds_text(g.final_normalised, 2, sign=False),
                f"`{folder}/`",
            ]
        )
        keys.append((env, method != "dida", method, steps, folder))
    rows = [rows[i] for i in sorted(range(len(rows)), key=lambda i: keys[i])]
    head = ["task", "method", "own env steps", "seeds", "expert, undelayed", "expert, naive",
            "random", "final", "normalised", "folder"]  # fmt: skip
    return md_table(head, rows) + f'\n\n{STD_NOTE}; a single seed says "1 seed".'


def control_headline(results: Results) -> str:
    """One sentence per task for the README: DIDA's and the naive expert's normalised score."""
    d = _control(results)
    rows = []
    for env, g in _main_dida(d).items():
        rows.append(
            [
                env,
                f"{_steps(g.env_steps.max())}, {len(g)} seeds",
                seeds_text(g.final_normalised, 2, sign=False),
                seeds_text(g.naive_normalised, 2, sign=False),
            ]
        )
    head = [
        "task (delay 5 steps)",
        "DIDA's own steps",
        "DIDA, normalised",
        "expert naive, normalised",
    ]
    return md_table(head, rows) + (
        f"\n\nNormalised = (score − random) / (undelayed expert − random), per seed; {STD_NOTE}."
    )


def control_findings(results: Results) -> str:
    """The comparisons the control page states, each with its interval over seeds."""
    from fxdelay.control.compare import VARIANTS

    d = _control(results)
    dida = _main_dida(d)
    out = []
    for env, g in dida.items():
        iv = paired_t_interval(g.final_normalised - g.naive_normalised)
        out.append(
            f"- {env}: DIDA − naive expert (normalised, paired over {len(g)} seeds, 95 % t "
            f"interval): {verdict(iv)}; per-seed DIDA finals "
            f"{', '.join(f'{v:.2f}' for v in g.final_normalised)}."
        )
    for env, g in dida.items():
        for (method, _folder), b in d[(d["env"] == env) & (d["method"] != "dida")].groupby(
            ["method", "folder"]
        ):
            both = g.merge(b, on="seed", suffixes=("_d", "_b"))
            if len(both) < 2:
                continue
            iv = paired_t_interval(both.final_normalised_b - both.final_normalised_d)
            out.append(
                f"- {env}: {_METHOD.get(method, method)} ({_steps(b.env_steps.max())} steps) − DIDA "
                f"({_steps(g.env_steps.max())}), normalised, paired on seeds "
                f"{', '.join(map(str, both.seed))}: {verdict(iv, 3)}."
            )
        for folder, v in d[(d["env"] == env) & (d["method"] == "dida")].groupby("folder"):
            if folder == g.folder.iloc[0] or folder in VARIANTS.values():
                continue  # the imitation variants are compared at equal steps (control.variants)
            both = g.merge(v, on="seed", suffixes=("_d", "_v"))
            if len(both) >= 2:
                iv = paired_t_interval(both.final_normalised_v - both.final_normalised_d)
                what = verdict(iv, 3)
            else:
                what = (
                    f"{both.final_normalised_v.iloc[0]:.2f} against {both.final_normalised_d.iloc[0]:.2f} "
                    "(1 seed: no interval)"
                )
            out.append(
                f"- {env}: `{folder}/` ({_steps(v.env_steps.max())} steps) against `{g.folder.iloc[0]}/`, "
                f"normalised, paired on seeds {', '.join(map(str, both.seed))}: {what}."
            )
    return "\n".join(out)


def control_comparison(results: Results) -> str:
    """The equal-budget table of :mod:`fxdelay.control.compare` (issue 21)."""
    from fxdelay.control import compare

    root = results.root / "control"
    return compare.equal_budget_markdown(compare.equal_budget_rows(compare.load_comparison(root)))


def control_reach(results: Results) -> str:
    """Per task and method, the own steps at which each seed first reached half and 0.9 of
    the expert (:func:`fxdelay.control.compare.reach_rows`): sample efficiency per method."""
    from fxdelay.control import compare

    return compare.reach_markdown(
        compare.reach_rows(compare.load_comparison(results.root / "control"))
    )


def control_delays(results: Results) -> str:
    """The Pendulum delay sweep, each method at its fixed budget
    (:func:`fxdelay.control.compare.delay_rows`)."""
    from fxdelay.control import compare

    return compare.delay_markdown(compare.delay_rows(results.root / "control"))


def control_variants(results: Results) -> str:
    """DIDA's imitation variants on HalfCheetah against today's DIDA (issue 22)."""
    from fxdelay.control import compare

    return compare.variants_markdown(compare.variant_rows(results.root / "control"))


def control_variants_summary(results: Results) -> str:
    """The variants table in one sentence per task (:func:`fxdelay.control.compare.variants_summary`)."""
    from fxdelay.control import compare

    return compare.variants_summary(compare.variant_rows(results.root / "control"))


def _per_seed(d: dict[int, float]) -> tuple[str, str]:
    """``seed: difference`` for each paired seed, and how many are above / below 0 at the
    three decimals shown (a seed shown as 0.000 counts as neither)."""
    shown = {s: _signed3(v) for s, v in sorted(d.items())}
    higher = sum(v.startswith("+") for v in shown.values())
    lower = sum(v.startswith("-") for v in shown.values())
    tie = len(shown) - higher - lower
    count = f"{higher} higher, {lower} lower" + (f", {tie} equal" if tie else "")
    return ", ".join(f"{s}: {v}" for s, v in shown.items()), f"{count} (of {len(shown)})"


def control_variants_seeds(results: Results) -> str:
    """The variants table's paired differences seed by seed, with how many seeds lie on
    each side of 0. The prose reads these signs ("ahead on every paired seed", "below on
    two of the three") to say where more seeds might settle an interval that holds 0; the
    interval alone does not show them."""
    from fxdelay.control import compare

    found = compare.variant_rows(results.root / "control")
    scores = {(r["task"], r["budget"], r["variant"]): r["normalised"] for r in found}
    # today's DIDA: the one row of each study that is not paired with it
    todays = {(r["task"], r["budget"]): r["normalised"] for r in found if "minus_today" not in r}
    rows = []
    for r in found:
        if "minus_today" not in r:
            continue
        study = (r["task"], r["budget"])
        own = r["normalised"]
        today = todays[study]
        rows.append(
            [
                r["task"],
                f"{r['budget']:,}",
                r["variant"],
                *_per_seed({s: v - today[s] for s, v in own.items() if s in today}),
            ]
        )
        if "minus_best" in r:
            best = scores[(*study, r["best"])]
            text, count = _per_seed({s: v - best[s] for s, v in own.items() if s in best})
            rows[-1] += [f"vs {r['best']}: {text}", count]
        else:
            rows[-1] += ["", ""]
    head = [
        "task, delay 5",
        "own env steps",
        "imitation step",
        "variant − today's DIDA, normalised, per seed (seed: difference)",
        "seeds where the variant is higher / lower than today's DIDA",
        "variant − the study's best variant, per seed",
        "seeds where it is higher / lower than the best",
    ]
    return md_table(head, rows) + (
        "\n\nThe paired differences of the variants table, seed by seed (10 test episodes "
        "per seed, the same episodes on both sides); counted at the three decimals shown. "
        "The signs alone are no test: the intervals are the variants table's."
    )


def control_expert_speed(results: Results) -> str:
    """Variant (d): the same DIDA imitating a slower and a faster zoo expert (issue 22)."""
    from fxdelay.control import compare

    return compare.expert_speed_markdown(compare.expert_speed_rows(results.root / "control"))


#: The committed ``diagnose profile`` folders of HalfCheetah, in the order they were run.
HC_DIAGNOSTICS = ("control/hc-diagnostics", "control/hc-diagnostics-e", "control/hc-diagnostics-d")


def _profiled_steps(results: Results, trial: str, seed: int) -> str:
    """The own env steps a profiled policy had learnt from, read from the ``summary.csv`` of
    the committed copy of its run (``reports/<run kind>/<folder>/trials/...`` ->
    ``control/<folder>/``): profiles at 200k and at 500k sit in one table."""
    rel = f"control/{Path(trial).parts[2]}/summary.csv"
    if not results.exists(rel):
        return "not committed"
    d = results.csv(rel)
    steps = d.loc[(d["method"] == "dida") & (d["seed"] == seed), "env_steps"]
    return f"{int(steps.iloc[0]):,}" if len(steps) else "not committed"


def control_hc_diagnostics(results: Results) -> str:
    """Issue 22's diagnostics, one row per profiled imitator: imitation error, |action| of
    imitator and expert on the same true states, forward speed, and (belief, rollout) the
    error of the imitator's own prediction of the true state."""
    rows = []
    for folder in HC_DIAGNOSTICS:
        if not results.exists(f"{folder}/profiles.json"):
            continue
        for label, p in results.json(f"{folder}/profiles.json").items():
            err = p.get("state_prediction_mse_per_step")
            rows.append(
                [
                    label,
                    _profiled_steps(results, p["trial"], p["seed"]),
                    f"{p['seed']}",
                    f"{np.mean(p['imitation_mse_per_dim']):.3f}",
                    f"{np.mean(p['mean_abs_action_imitator']):.3f}",
                    f"{np.mean(p['mean_abs_action_expert']):.3f}",
                    f"{p['speed_imitator_mean']:.2f}",
                    f"{p['speed_expert_undelayed_mean']:.2f}",
                    "not measured" if err is None else ", ".join(f"{e:.3f}" for e in err),
                    f"`{folder.split('/', 1)[1]}/`",
                ]
            )
    head = [
        "imitator (HalfCheetah-v5, delay 5)",
        "own env steps of the profiled policy",
        "seed",
        "imitation MSE (mean over action dims)",
        "mean abs action, imitator",
        "mean abs action, expert on the same true states",
        "forward speed, imitator",
        "forward speed, expert undelayed",
        "state-prediction MSE at act time (standardised; per pending step, oldest first)",
        "folder",
    ]
    return md_table(head, rows) + (
        "\n\nEach row: `python -m fxdelay.control.diagnose profile`, 5 held-out test episodes "
        "of that run's seed, the expert labelling the true state at every step the imitator "
        "plays."
    )


#: The reference folder measured under the pinned libraries (``expert eval``, 3 seeds), and
#: the task and expert whose committed folders are re-normalised with it.
REFERENCES_FRESH = "refs-mujoco-4.2.0"


def _signed3(x: float) -> str:
    return "0.000" if abs(x) < 5e-4 else f"{x:+.3f}"


def control_references(results: Results) -> str:
    """Which committed folders carry which references (copied trials share one set), and
    what the published HalfCheetah normalised scores become with today's measurement."""
    from fxdelay.control import references as refs

    root = results.root / "control"
    sets = refs.reference_sets(root)
    rows = []
    for s in sets:
        seed0 = min(s.returns)
        rows.append(
            [
                s.task,
                s.expert,
                " / ".join(f"{s.mean(seed0, r):.1f}" for r in refs.REFERENCES) + f" (seed {seed0})",
                ", ".join(str(k) for k in sorted(s.returns)),
                s.first,
                ", ".join(sorted(s.mujoco)),
                ", ".join(f"`{f}/`" for f in refs.same_random(s, sets)) or "none",
                ", ".join(f"`{f}/`" for f in s.folders),
            ]
        )
    head = [
        "task",
        "expert",
        "references: undelayed / naive / random (mean of 10 test episodes)",
        "seeds",
        "first committed",
        "MuJoCo recorded",
        "same random reference, to the last bit, as",
        "folders carrying this set",
    ]
    fresh = REFERENCES_FRESH
    renorm = refs.renormalised_rows(root, fresh)
    change = [
        [
            f"`{r['folder']}/`",
            r["method"],
            ", ".join(str(k) for k in r["seeds"]),
            f"{r['own']:.3f}",
            f"{r['fresh']:.3f}",
            _signed3(r["fresh"] - r["own"]),
        ]
        for r in renorm
    ]
    head2 = [
        "folder",
        "final of",
        "seeds",
        "normalised, folder's references (mean over seeds)",
        f"normalised, `{fresh}/` references",
        "change",
    ]
    biggest = max((abs(r["fresh"] - r["own"]) for r in renorm), default=0.0)
    return (
        md_table(head, rows)
        + "\n\nOne row per distinct measurement (every seed's three references equal to the last bit); "
        "a folder listed with others holds copies of the first one's `expert` trials "
        '(`run_ctrl.sh`\'s `seed_refs`). "same random" names the sets whose random '
        "reference is this one's on every common seed: it needs no expert, so it depends on "
        "the simulator alone.\n\n"
        + md_table(head2, change)
        + f"\n\nEvery committed HalfCheetah zoo-SAC folder re-normalised, seed by seed, with "
        f'the references of `{fresh}/` (measured under the pinned MuJoCo); "expert naive" '
        "is the expert acting on the delayed state, each side with its own measurement. "
        f"Largest change: {biggest:.3f}."
    )


def control_comparison_summary(results: Results) -> str:
    """The one-paragraph verdict of the equal-budget comparison, per task and baseline."""
    from fxdelay.control import compare

    rows = compare.equal_budget_rows(compare.load_comparison(results.root / "control"))
    return compare.summary_paragraph({"equal_budget": rows})


BENCH_CONTROL = "bench/control.json"


def _bench(results: Results, rel: str) -> tuple[dict, str]:
    """A benchmark file's figures and one line of what it was measured on. Reads the shared
    format (``benchmarks/timing.py:write_result``: ``figures``, ``machine``) and the
    per-case one (``cases``, ``machine_after``) some scripts write."""
    b = results.json(rel)
    m = b.get("machine") or b.get("machine_after") or {}
    load = m.get("load_average_1_5_15") or m.get("load_average") or ["?"]
    when = b.get("measured_utc") or b.get("measured_at_utc") or "?"
    facts = (
        f"`{b.get('command', '?')}` at commit `{(b.get('commit') or 'unknown')[:10]}`, {when}, "
        f"{m.get('cores', m.get('cpus', '?'))} cores, load average "
        f"{round(load[0], 2) if isinstance(load[0], float) else load[0]} when it finished, torch "
        f"{m.get('versions', {}).get('torch', '?')}"
    )
    return b.get("figures", b.get("cases", {})), facts


def _iteration_costs(its: list[dict]) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds per DIDA iteration, in either key style of bench_learning."""
    wall = [r.get("iteration_wall_s", r.get("fit_s", 0) + r.get("tables_s", 0)) for r in its]
    cpu = [r.get("iteration_cpu_s", r.get("cpu_s", float("nan"))) for r in its]
    return wall, cpu


def control_throughput(results: Results) -> str:
    """Collection and training speed, before and after issue 13, from the benchmark file."""
    f, facts = _bench(results, BENCH_CONTROL)
    rows = []
    for env, r in f["collect"].items():
        rows.append(
            [
                f"{env} collection, imitator acting",
                f"{r['before_steps_per_s']:,.0f} steps/s ({r['before_n_envs']} envs)",
                f"{r['after_steps_per_s']:,.0f} steps/s ({r['after_n_envs']} envs)",
                f"× {r['ratio']:.2f}",
            ]
        )
    train = f["train"]
    labels = list(train)
    for label in labels[1:]:
        t = train[label]
        lo, hi = t["mse_ratio_geomean_ci95"]
        rows.append(
            [
                f"training: {label}",
                seeds_text(train[labels[0]]["seconds"], 2, sign=False) + " s",
                seeds_text(t["seconds"], 2, sign=False) + " s",
                f"× {t['speedup']:.2f}; held-out MSE / before {np.exp(np.mean(np.log(t['mse_ratio_vs_before']))):.2f} [{lo:.2f}, {hi:.2f}]",
            ]
        )
    head = ["what", f"before ({labels[0]})", "after", "ratio"]
    return md_table(head, rows) + (
        f"\n\nMeasured by {facts}. Seconds are mean ± std over the training seeds (ddof = 1); "
        "the MSE ratio is the geometric mean with its 95 % bootstrap interval over seeds "
        "(1 inside the interval: no detectable difference in imitation loss)."
    )


BENCH_CONTROL_SAC = "bench/control_sac.json"
#: bench_control_sac.py's cases, as the table names them (the first is the yardstick)
SAC_IMPLEMENTATIONS = {
    "sb3_sac": "SB3 SAC (the baselines' implementation)",
    "sb3_sac_train_every_50": 'SB3 SAC, "train every 50 steps" (`train_freq=50, gradient_steps=50`)',
    "sbx_sac": "SBX SAC (JAX, `sbx-rl`)",
    "sb3_trpo": "SB3-contrib TRPO (SB3 defaults)",
}


def _rounds(case: dict[str, Any]) -> list[float]:
    """A bench case's rate per CPU-second in each round (one value for a single timing)."""
    runs = [r for r in case.get("runs", [case]) if "steps_per_cpu_s" in r]
    return [float(r["steps_per_cpu_s"]) for r in runs]


def control_sac_speed(results: Results) -> str:
    """Training steps per CPU-second of each SAC implementation and of TRPO, measured side
    by side in one run (issue 21), and what a 200k-step baseline run costs at that rate.
    Per CPU-second, because the wall-clock rates on a shared box swing with the other jobs'
    load. The bench times every implementation once per round; the ratio to SB3 SAC is
    taken within each round (same load) and its t interval over the rounds says whether a
    speed-up is more than the box's noise."""
    b = results.json(BENCH_CONTROL_SAC)
    _, facts = _bench(results, BENCH_CONTROL_SAC)
    r = b["results"]
    base = _rounds(r["sb3_sac"])
    rows, words = [], []
    for key, label in SAC_IMPLEMENTATIONS.items():
        v = r.get(key, {})
        rates = _rounds(v)
        if not rates:
            continue
        versions = ", ".join(f"{k} {x}" for k, x in v.get("versions", {}).items())
        rate = paired_t_interval(rates)
        n = min(len(rates), len(base))
        ratio = paired_t_interval([rates[i] / base[i] - 1 for i in range(n)])
        ratio_text = f"{ratio.estimate + 1:.2f}"
        if n >= 2 and key != "sb3_sac":
            ratio_text += f" [{ratio.low + 1:.2f}, {ratio.high + 1:.2f}]"
            if not ratio.excludes_zero:
                verdict_words = "no detectable difference from SB3 SAC"
            else:
                side = "faster" if ratio.low > 0 else "slower"
                verdict_words = f"{side} than SB3 SAC beyond noise"
            words.append(f"{label.split(' (')[0]}: {verdict_words}")
        rate_text = f"{rate.estimate:,.1f}"
        if len(rates) >= 2:
            rate_text += f" [{rate.low:,.1f}, {rate.high:,.1f}]"
        rows.append(
            [
                label + (f" ({versions})" if versions else ""),
                f"{v['steps']:,}",
                str(len(rates)),
                rate_text,
                ratio_text,
                f"{200_000 / rate.estimate / 60:,.0f}",
            ]
        )
    head = [
        "implementation",
        "steps timed per round",
        "rounds",
        "steps per CPU-second (mean, 95 % t interval over rounds)",
        "× SB3 SAC (per round, 95 % t interval)",
        "CPU-minutes per 200k steps",
    ]
    if len(base) >= 2:
        tail = (
            "Every implementation is timed once per round, the order rotating between rounds; "
            "the ratio is taken within a round. " + "; ".join(words) + "."
        )
    else:
        tail = "One timing per implementation, so the ratios carry no interval."
    return md_table(head, rows) + (f"\n\nMeasured by {facts} ({b['what']}). " + tail)


def control_coverage(results: Results) -> str:
    """What of issue 21's baseline grid is committed, and what the rest costs: per task and
    baseline, each seed's own steps against the target, priced at the benchmarked training
    rate of SB3 SAC and TRPO (``bench/control_sac.json``; HalfCheetah's rate for every task)."""
    from fxdelay.control import compare

    r = results.json(BENCH_CONTROL_SAC)["results"]
    rates = {"sac": r["sb3_sac"]["steps_per_cpu_s"], "trpo": r["sb3_trpo"]["steps_per_cpu_s"]}
    rows = compare.coverage_rows(compare.load_comparison(results.root / "control"), rates)
    return compare.coverage_markdown(rows) + (
        f"\n\nCPU-hours = own steps missing / the benchmarked rate ({rates['sac']:.1f} SAC and "
        f"{rates['trpo']:,.0f} TRPO training steps per CPU-second, delayed HalfCheetah-v5, one "
        "thread; test episodes come on top): the cost on one core of this box."
    )


def control_minibatch(results: Results) -> str:
    """The minibatch choice in one sentence, with the bench's own ratios."""
    f, _ = _bench(results, BENCH_CONTROL)
    train = f["train"]
    plain = next((v for k, v in train.items() if k.startswith("batch 256")), None)
    default = next((v for k, v in train.items() if k.startswith("now")), None)
    parts = []
    if plain:
        parts.append(f"× {plain['speedup']:.1f} faster training with plain Adam")
    if default:
        lo, hi = default["mse_ratio_geomean_ci95"]
        parts.append(
            f"× {default['speedup']:.1f} with the default `DIDA.train()` (fused Adam, inputs "
            f"standardised once), held-out imitation loss ratio [{lo:.2f}, {hi:.2f}]"
        )
    return (
        "256 rows at lr 4e-3 instead of the paper's 64 at 1e-3: "
        + "; ".join(parts)
        + (" (`docs/results/bench/control.json`).")
    )


# --- benchmarks ----------------------------------------------------------------------


def bench_summary(results: Results) -> str:
    """The headline figure of every benchmark file, with what it was measured on."""
    rows = []
    for path in results.glob("bench/*.json"):
        rel = f"bench/{path.name}"
        b = results.json(rel)
        if "figures" not in b and "cases" not in b:  # a script not yet on benchmarks/timing.py
            rows.append([path.stem, "(its own format)", f"`docs/results/bench/{path.name}`"])
            continue
        f, facts = _bench(results, rel)
        for what, value in _bench_lines(path.stem, f):
            rows.append([path.stem, what, value])
        rows.append([path.stem, "measured by", facts])
    return md_table(["benchmark", "what", "figure"], rows)


def _bench_lines(name: str, f: dict) -> list[tuple[str, str]]:
    if name == "data":
        imp = f.get("import", {})
        out = [
            (f"import {k.replace('_', ' ')}", f"{v['rows_per_s']:,.0f} rows/s ({v['rows']:,} rows)")
            for k, v in imp.items()
            if isinstance(v, dict)
        ]
        for k in ("load_bars_one_year_ms", "load_bars_four_years_ms", "store_info_four_years_ms"):
            if k in f:
                out.append((k.removesuffix("_ms").replace("_", " "), f"{f[k]:.1f} ms"))
        if "data_info_process" in f:
            out.append(
                ("`fxdelay data info` (process)", f"{f['data_info_process']['wall_s']:.2f} s")
            )
        return out
    if name == "backtest":
        return [
            ("vectorised backtest, one year", f"{f['backtest_bars_per_s']:,.0f} bars/s ({f['decisions']:,} decisions)"),
            ("against stepping the gym env", f"× {f['vectorised_over_env']:,.0f}"),
            ("against backtesting.py", f"× {f['vectorised_over_backtesting_py']:,.0f} (P&L difference {f['backtesting_py_pnl_difference']:.1e})"),
        ]  # fmt: skip
    if name == "learning":
        out = []
        if "fqi-decomposed" in f:
            out.append(
                ("FQI iteration (3 regressors)", f"{f['fqi-decomposed']['s_per_iteration']:.1f} s")
            )
        if "fqi-nine-pairs" in f:
            out.append(
                (
                    "FQI iteration, nine (position, action) pairs",
                    f"{f['fqi-nine-pairs']['s_per_iteration']:.1f} s",
                )
            )
        for case, v in f.items():
            if case.startswith("dida-") and isinstance(v, dict) and v.get("iterations"):
                wall, _ = _iteration_costs(v["iterations"])
                out.append(
                    (
                        f"{case} iteration (fit + tables)",
                        f"{np.mean(wall):.1f} s wall, mean of {len(wall)} iteration(s)",
                    )
                )
        return out
    if name == "control":
        return [
            (f"{env} collection", f"{r['after_steps_per_s']:,.0f} steps/s (× {r['ratio']:.2f})")
            for env, r in f["collect"].items()
        ]
    return []


def imitators_cost(results: Results) -> str:
    """What a DIDA iteration costs per imitator, from ``benchmarks/bench_learning.py``."""
    f, facts = _bench(results, "bench/learning.json")
    rows = []
    for case, v in f.items():
        if not (case.startswith("dida-") and isinstance(v, dict) and v.get("iterations")):
            continue
        its = v["iterations"]
        wall, cpu = _iteration_costs(its)
        last = its[-1]
        rows.append(
            [
                f"`{case}`: {v.get('config', '')}",
                len(its),
                f"{np.mean(wall):.1f}",
                f"{np.mean(cpu):.1f}",
                f"{last['model_mb']:.1f}",
                f"{last.get('agreement_expert_path', float('nan')):.3f} / {last.get('agreement_own_path', float('nan')):.3f}",
            ]
        )
    head = [
        "imitator",
        "iterations timed",
        "wall s / iteration",
        "CPU s / iteration",
        "model MB",
        "2018 agreement (expert path / own path), last iteration",
    ]
    return md_table(head, rows) + f"\n\nMeasured by {facts}."


# --- the README's commands ---------------------------------------------------------

TIMINGS = {
    "main_job": "command 1 (install from nothing, import, the default `fxdelay backtest --year 2019`, cold) from a clean clone",
    "backtest_cold": "the default `fxdelay backtest --year 2019` alone, cold (only the imported store), from a clean clone",
    "backtest_warm": "`fxdelay backtest --year 2019` again (models reused)",
    "tests": "command 2 (install from nothing, then the default test set) from a clean clone",
}


def timing_commands(results: Results) -> str:
    """How long the README's commands took, from ``docs/results/timing/*.json``."""
    lines = []
    for name, what in TIMINGS.items():
        rel = f"timing/{name}.json"
        if not results.exists(rel):
            continue
        t = results.json(rel)
        f, m = t["figures"], t["machine"]
        load = f.get("load_average_before") or ["?"]
        tail = f" (its last line: `{f['last_line']}`)" if name == "tests" else ""
        lines.append(
            f"- {what}: **{f['wall_s'] / 60:.1f} min** wall, {f['cpu_s'] / 60:.1f} CPU-min, on "
            f"{m['cores']} cores at load average {load[0]} before it started; "
            f"measured {t['measured_utc'][:10]} at commit `{(t.get('commit') or '?')[:10]}`{tail}."
        )
    if not lines:
        return "No timing has been committed yet (`docs/results/timing/`)."
    return "\n".join(lines) + (
        "\n\nEach file in `docs/results/timing/` holds the exact command, the commit, how it "
        "was measured (`scripts/timed.py` or `/usr/bin/time`) and the machine's facts; the "
        "machine was shared by five jobs, so an idle one is faster."
    )


# --- fill models (scripts/fill_models.py) ---------------------------------------------

FILL = "fill_models/fill_models.json"


def _errors(results: Results) -> pd.DataFrame:
    e = pd.DataFrame(results.json(FILL)["errors"])
    e["kind"] = e["model"].str.replace(r":\d+$", "", regex=True)
    return e


def fill_models_errors(results: Results) -> str:
    """How well each model places the +10 s fill against the real ticks, per tick day."""
    e = _errors(results)
    days = sorted(e["test_day"].dropna().unique())
    fits = e[e["kind"] != "line residual sd vs bridge's predicted sd"]
    groups = [
        ("the open (no move)", fits["kind"] == "open (no move)"),
        ("line", fits["kind"] == "line"),
        ("calibrated, in sample", (fits["kind"] == "calibrated") & (fits["sample"] == "in")),
        ("calibrated, out of sample (fit on the other day)", (fits["kind"] == "calibrated") & (fits["sample"] == "out")),
        ("bridge (10 path seeds, mean)", fits["kind"] == "bridge"),
        ("real ticks", fits["kind"] == "real ticks"),
    ]  # fmt: skip
    rows = []
    for label, sel in groups:
        g = fits[sel].groupby("test_day")[["rmse_pip", "slope"]].mean()
        if g.empty:
            continue
        rows.append(
            [label]
            + [f"{g.loc[d, 'rmse_pip']:.3f}" if d in g.index else "—" for d in days]
            + [" / ".join(f"{g.loc[d, 'slope']:.2f}" if d in g.index else "—" for d in days)]
        )
    sd = e[e["kind"] == "line residual sd vs bridge's predicted sd"].set_index("test_day")
    head = (
        ["model"]
        + [f"RMSE {d[5:]} (pip)" for d in days]
        + [f"slope {' / '.join(d[5:] for d in days)}"]
    )
    note = (
        "RMSE of the fill at +10 s against the real Dukascopy bid, 07-17 UTC; slope = share "
        "of the move from the previous close to the bar's close covered by +10 s."
    )
    if len(sd):
        note += (
            " The line's residual sd at +10 s is "
            + ", ".join(
                f"{sd.loc[d, 'rmse_pip']:.2f} pip on {d[5:]} (the bridge's own sd there: {sd.loc[d, 'bias_pip']:.2f})"
                for d in days
                if d in sd.index
            )
            + "."
        )
    return md_table(head, rows) + "\n\n" + note


def fill_models_coefficients(results: Results) -> str:
    """The calibrated model's coefficients at +10 s, fitted on each tick day."""
    j = results.json(FILL)
    parts = []
    for day, c in j["cross_calibrations"].items():
        k = c["knots_s"].index(10.0)
        parts.append(
            f"fitted on {', '.join(c['fitted_on']) or day}: a(1/6) = {c['coef_close_minus_open'][k]:+.2f}, "
            f"b(1/6) = {c['coef_high_plus_low_minus_2open'][k]:+.2f}"
        )
    return (
        "Calibrated fill `open + a(f) (close - open) + b(f) (high + low - 2 open)`, least "
        "squares on the ticks at 5-s knots; at f = 1/6 (10 s): " + "; ".join(parts) + "."
    )


def fill_models_two_days(results: Results) -> str:
    """The policies' P&L over the two tick days under each fill model, against the line."""
    p = pd.DataFrame(results.json(FILL)["pnl_two_days"])
    p["kind"] = p["model"].str.replace(r":\d+$", "", regex=True)
    rows = []
    for policy, g in p.groupby("policy", sort=False):
        line = g[g["model"] == "line"]["return_bp"].iloc[0]
        cells = [policy, f"{line:+.1f}"]
        for kind in ("calibrated (fit on the other day)", "real ticks"):
            r = g[g["model"] == kind]
            if r.empty:
                cells.append("—")
                continue
            r = r.iloc[0]
            cells.append(
                f"{r.return_bp:+.1f}; vs line: "
                + verdict(interval(r.minus_line_bp, r.ci_low_bp, r.ci_high_bp, r.p_value), 1)
            )
        b = g[g["kind"] == "bridge"]["return_bp"]
        cells.append(seeds_text(b, 1).replace("(1 seed)", "(1 path)") if len(b) else "—")
        rows.append(cells)
    head = ["policy", "line (bp)", "calibrated, fit on the other day (bp)", "real ticks (bp)", "bridge, mean ± sd over path seeds (bp)"]  # fmt: skip
    return md_table(head, rows) + (
        "\n\nbp of the invested amount over 2019-02-04/05; intervals are 95 % paired "
        "bootstraps of model minus line over half-hour blocks; the bridge's ± is the sample "
        "std over its 10 path seeds (ddof = 1)."
    )


def fill_models_latency(results: Results) -> str:
    """The 2019 latency curve under the line and the calibrated fill, and DIDA at 10 s."""
    c = pd.DataFrame(results.json(FILL)["latency_2019"])
    rows = []
    for r in c.itertuples(index=False):
        lo, hi = r.ci_pct
        extra = ""
        if isinstance(getattr(r, "bridge_pct_mean_sd", None), list):
            m, s = r.bridge_pct_mean_sd
            extra = f"bridge {m:+.2f} ± {s:.2f} over path seeds"
        rows.append(
            [
                r.seed,
                r.policy,
                f"{r.delay_s:g} s",
                f"{r.line_pct:+.2f}",
                f"{r.calibrated_pct:+.2f}",
                verdict(interval(r.calibrated_minus_line_pct, lo, hi, r.p)),
                extra,
            ]
        )
    head = ["seed", "policy", "delay", "line %", "calibrated %", "calibrated − line (points)", ""]
    naive = c[c["policy"] == "naive expert"].set_index(["seed", "delay_s"])
    seeds = sorted(naive.index.get_level_values(0).unique())
    cost = {
        m: " / ".join(f"{naive.loc[(s, 0.0), m] - naive.loc[(s, 10.0), m]:.2f}" for s in seeds)
        for m in ("line_pct", "calibrated_pct")
    }
    return md_table(head, rows) + (
        "\n\n2019, % of the invested amount; intervals are 95 % paired day-block bootstraps "
        f"of calibrated minus line on the same days. So 10 s cost the naive expert "
        f"{cost['line_pct']} points under the line and {cost['calibrated_pct']} under the "
        f"calibrated fill (seeds {' / '.join(map(str, seeds))})."
    )


# --- issue 18: label worlds and delayed FQI (docs/results/learning_2019/) ----------------

LEARNING = "learning_2019/decomposition.csv"
LEARN_POLICIES = {
    "expert": "expert, 0 s",
    "naive": "expert naive, 10 s",
    "dida": "DIDA (Extra Trees), 10 s",
    "dfqi": "delayed FQI, 10 s",
}
LEARN_TERMS = {
    "delay_cost": "(a) delay cost",
    "adaptation_effect": "(c) DIDA − imitator@0 s",
    "dfqi_minus_naive": "(d) delayed FQI − naive",
    "dida_minus_naive": "DIDA − naive",
    "dida_minus_dfqi": "DIDA − delayed FQI",
}


def _learning(results: Results) -> pd.DataFrame:
    d = results.csv(LEARNING)
    d["seed"] = d["seed"].astype(str)
    return d


def _learning_cell(g: pd.DataFrame, quantity: str, words: bool) -> tuple[str, str]:
    """(seed-mean policy's interval or verdict, mean ± std over the seeds' own estimates)."""
    q = g[g["quantity"] == quantity]
    mean = q[q["seed"] == "mean"]
    if mean.empty:
        return "—", "—"
    r = mean.iloc[0]
    iv = interval(r.estimate, r.ci_low, r.ci_high, r.p_value)
    per_seed = q[q["seed"].str.fullmatch(r"\d+")]["estimate"]
    return (verdict(iv) if words else ci_text(iv)), seeds_text(per_seed)


def learning_headline(results: Results) -> str:
    """The default (Extra Trees DIDA, bars labels, line fills) with delayed FQI beside it."""
    d = _learning(results)
    g = d[(d["world"] == "bars") & (d["fill_model"] == "linear")]
    n = len(g[g["seed"].str.fullmatch(r"\d+")]["seed"].unique())
    rows = [[label, *_learning_cell(g, q, False)] for q, label in LEARN_POLICIES.items()]
    rows += [[label, *_learning_cell(g, q, True)] for q, label in LEARN_TERMS.items()]
    head = ["2019, % of the invested amount", "seed-mean policy [95 % interval]", f"over {n} seeds"]
    its = results.json("learning_2019/manifest.json")["config"].get("dida_iterations", "?")
    return md_table(head, rows) + (
        f"\n\n{STD_NOTE}. From `docs/results/{LEARNING}` (label world `bars`, linear "
        f"fills, DIDA runs of {its} iterations, the study's budget; its README describes "
        "every column)."
    )


def learning_worlds(results: Results) -> str:
    """Every label world and fill model: the terms that measure latency won back."""
    d = _learning(results)
    rows = []
    for (world, fill), g in d.groupby(["world", "fill_model"], sort=False):
        rows.append(
            [world, fill, int(g["seeds"].max()) if "seeds" in g else "?"]
            + [_learning_cell(g, q, True)[0] for q in ("delay_cost", "adaptation_effect", "dfqi_minus_naive", "dida_minus_naive")]
        )  # fmt: skip
    head = ["label world", "2019 fills", "seeds", "(a) delay cost", "(c) DIDA − imitator@0 s", "(d) delayed FQI − naive", "DIDA − naive"]  # fmt: skip
    return md_table(head, rows) + (
        "\n\nSeed-mean policies, 2019, points of return; 95 % day-block bootstrap intervals, "
        f"paired on the same days. From `docs/results/{LEARNING}`."
    )


# --- issue 24: the cross-pair table (docs/results/pairs_2019/) ---------------------------

PAIRS = "pairs_2019"
PAIR_POLICIES = {
    "expert": "expert, 0 s",
    "naive": "expert naive",
    "dida": "DIDA",
    "dfqi": "delayed FQI",
}


def _years(cell: object) -> str:
    years = sorted(int(y) for y in str(cell).split())
    return f"{years[0]}-{years[-1]}" if len(years) > 1 else str(years[0])


def pairs_table(results: Results) -> str:
    """Per pair: its years, the seed-mean policies, the delay cost (a) in words chosen by
    its interval, and trades per day; then which pairs' (a) is detectable from zero."""
    d = results.csv(f"{PAIRS}/pairs.csv")
    timing = results.json(f"{PAIRS}/timing.json")
    delay = results.json(f"{PAIRS}/manifest.json")["config"]
    delay_s = next(iter(delay.values()))["market"]["delay_s"]
    rows = []
    for _, r in d.iterrows():
        cells = [r.symbol, _years(r.train_years), str(r.validation_year)]
        for k in PAIR_POLICIES:
            est = r[f"{k}_return_pct"]
            cells.append(
                "—" if pd.isna(est) else ci_text(interval(est, r[f"{k}_ci_low"], r[f"{k}_ci_high"]))
            )
        cost = interval(r.delay_cost, r.delay_cost_ci_low, r.delay_cost_ci_high, r.delay_cost_p)
        # a bootstrap p-value is never 0: below its resolution it prints as a bound
        cells += [verdict(cost), p_text(cost.p_value) if cost.p_value >= 0.001 else "< 0.001"]
        cells.append(f"{r.expert_trades_per_day:.1f} / {r.dida_trades_per_day:.1f}")
        rows.append(cells)
    head = ["pair", "trained on", "validated on", *PAIR_POLICIES.values()]
    head += ["(a) delay cost [95 % interval]", "p", "trades/day expert / DIDA"]
    apart = [
        r.symbol for _, r in d.iterrows() if r.delay_cost_ci_low > 0 or r.delay_cost_ci_high < 0
    ]
    held = [r.symbol for _, r in d.iterrows() if r.symbol not in apart]
    words = (
        f"(a) is detectable from zero on {len(apart)} of {len(d)} pairs"
        + (f" ({', '.join(apart)})" if apart else "")
        + (f"; no detectable difference on {', '.join(held)}" if held else "")
    )
    years = sorted(set(d["test_year"]))
    seeds = int(d["seeds"].max())
    return md_table(head, rows) + (
        f"\n\n{', '.join(map(str, years))} test year, {delay_s:g}-s delay, {seeds} seeds per "
        "pair; seed-mean policies in % of the invested amount, 95 % day-block bootstrap "
        f"intervals, (a) paired on the same days. {words}. From "
        f"`docs/results/{PAIRS}/pairs.csv` (command `{timing['command']}` at commit "
        f"`{timing['commit'][:10]}`; its time in `timing.json`)."
    )


def data_symbols(results: Results) -> str:
    """The symbol table as the code holds it (:data:`fxdelay.data.symbols.SYMBOLS`):
    each pair's pip, quote precision, default spread and plausible range. It reads the
    registry, not ``results`` (the table's one home is the code; the block keeps the
    page equal to it, and a test fails when a pair changes without publishing)."""
    from fxdelay.data.symbols import SYMBOLS

    rows = [
        [
            f"`{s.name}`",
            f"{s.pip:g}",
            str(s.decimals),
            f"{s.spread_pips:g} pip = {s.default_spread:g}",
            s.range_text(),
            s.help,
        ]
        for s in SYMBOLS.values()
    ]
    header = [
        "symbol",
        "pip",
        "decimals",
        "default spread",
        "plausible range",
        "lows and highs since 1990",
    ]
    return md_table(header, rows)
