"""The at-scale table of issue 13 from every sweep folder's summary.csv here (run after
collect.sh): per task, method, budget and folder, mean ± std over seeds of the final score,
the normalised final (alg - random) / (undelayed expert - random), and the references.
Writes table.md beside this file and prints it."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

here = Path(__file__).resolve().parent
frames = []
for f in sorted(here.glob("*/summary.csv")):
    d = pd.read_csv(f)
    d["folder"] = f.parent.name
    frames.append(d)
df = pd.concat(frames)


def ms(x: pd.Series, fmt: str = "{:.1f}") -> str:
    """Mean ± std over seeds (ddof = 1; the mean alone for one seed)."""
    if len(x) < 2:
        return fmt.format(x.mean())
    return (fmt + " ± " + fmt).format(x.mean(), x.std(ddof=1))


rows, keys = [], []
for (env, method, steps, folder), g in df.groupby(["env", "method", "env_steps", "folder"]):
    rows.append(
        {
            "task": env,
            "method": method.upper(),
            "own env steps": f"{steps:,}",
            "seeds": len(g),
            "expert, undelayed": ms(g.expert_undelayed),
            "expert, naive": ms(g.expert_naive),
            "random": ms(g.random),
            "final": ms(g.final),
            "normalised": ms(g.final_normalised, "{:.2f}"),
            "folder": f"`{folder}/`",
        }
    )
    keys.append((env, method, steps))
order = sorted(range(len(rows)), key=lambda i: keys[i])
table = pd.DataFrame([rows[i] for i in order])
cols = list(table.columns)
lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
lines += ["| " + " | ".join(str(v) for v in r) + " |" for r in table.itertuples(index=False)]
(here / "table.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
