"""Per-module mutation scores of the last `mutmut run` (scripts/mutation.sh), read through
mutmut's own result files. Run from the repository root.

    python scripts/mutation_report.py                 # every mutant judged so far
    python scripts/mutation_report.py --sample 120    # print a seeded sample of mutant names
    python scripts/mutation_report.py --names F       # the scores of the mutants listed in F

A full run of the seven core modules is ~3,100 mutants, hours on 2 shared cores; a seeded
sample of N mutants per module (the same names before and after a test change) gives the
score with a binomial interval in a fraction of that. Writes reports/mutation/scores.csv
and scores.md (survivors named) and prints the table.
"""

from __future__ import annotations

import argparse
import csv
from collections import Counter
from pathlib import Path

import numpy as np
from mutmut.mutation.data import SourceFileMutationData
from mutmut.stats import status_by_exit_code
from mutmut.utils.file_utils import walk_mutatable_files
from scipy.stats import binomtest


def _results() -> dict[str, dict[str, int | None]]:
    out = {}
    for path in sorted(walk_mutatable_files()):
        data = SourceFileMutationData(path=path)
        data.load()
        out[str(path)] = dict(data.exit_code_by_key)
    return out


def sample_names(per_module: int, seed: int = 0) -> list[str]:
    """``per_module`` mutant names of each module (all of them where it has fewer), drawn
    with a fixed seed from the sorted names, so a rerun draws the same ones."""
    rng = np.random.default_rng(seed)
    names = []
    for keys in _results().values():
        keys = sorted(keys)
        take = min(per_module, len(keys))
        names += [keys[i] for i in sorted(rng.choice(len(keys), take, replace=False))]
    return names


def report(only: set[str] | None = None) -> None:
    rows, survivors = [], {}
    for module, codes in _results().items():
        if only is not None:
            codes = {k: v for k, v in codes.items() if k in only}
        status = Counter(status_by_exit_code[v] for v in codes.values())
        killed, survived = status["killed"], status["survived"]
        timeout = status["timeout"]
        judged = killed + survived + timeout  # a mutant that hangs the tests counts as caught
        ci = binomtest(killed + timeout, judged).proportion_ci() if judged else None
        rows.append(
            {
                "module": module,
                "mutants": len(codes),
                "killed": killed,
                "survived": survived,
                "no_tests": status["no tests"],
                "timeout": timeout,
                "not_checked": status["not checked"],
                "other": len(codes)
                - killed
                - survived
                - timeout
                - status["no tests"]
                - status["not checked"],
                "score": round((killed + timeout) / judged, 3) if judged else "",
                "ci95": f"[{ci.low:.2f}, {ci.high:.2f}]" if ci else "",
            }
        )
        survivors[module] = sorted(
            k for k, v in codes.items() if status_by_exit_code[v] == "survived"
        )
    out = Path("reports/mutation")
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "scores.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    head = (
        "| module | mutants | killed | survived | no tests | timeout | not checked | other "
        "| caught / judged | 95% CI |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(str(v) for v in r.values()) + " |" for r in rows]
    lines.append("")
    for module, names in survivors.items():
        lines.append(f"{module}: {len(names)} survivors")
        lines += [f"  - {n}" for n in names]
    (out / "scores.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[: len(rows) + 2]))
    print(f"survivors listed in {out / 'scores.md'}; `mutmut show NAME` shows one as a diff")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--sample", type=int, help="print N mutant names per module and exit")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    p.add_argument("--names", type=Path, help="score only the mutants listed in this file")
    args = p.parse_args()
    if args.sample:
        print("\n".join(sample_names(args.sample, args.seed)))
        return
    report(set(args.names.read_text().split()) if args.names else None)


if __name__ == "__main__":
    main()
