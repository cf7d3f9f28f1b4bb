"""Per-module mutation scores of the last `mutmut run` (scripts/mutation.sh), through
mutmut's own result files: killed / judged, survivors named. Run from the repository root.

Writes reports/mutation/scores.csv and scores.md and prints the table.
"""

from __future__ import annotations

import csv
from pathlib import Path

from mutmut.mutation.data import SourceFileMutationData
from mutmut.stats import collect_stat, status_by_exit_code
from mutmut.utils.file_utils import walk_mutatable_files


def main() -> None:
    rows, survivors = [], {}
    for path in sorted(walk_mutatable_files()):
        data = SourceFileMutationData(path=path)
        data.load()
        s = collect_stat(data)
        judged = s.killed + s.survived + s.timeout + s.suspicious + s.segfault
        rows.append(
            {
                "module": str(path),
                "mutants": s.total,
                "killed": s.killed,
                "survived": s.survived,
                "no_tests": s.no_tests,
                "timeout": s.timeout,
                "other": s.suspicious + s.segfault + s.skipped + s.not_checked,
                "score": round(s.killed / judged, 3) if judged else float("nan"),
            }
        )
        survivors[str(path)] = sorted(
            k for k, v in data.exit_code_by_key.items() if status_by_exit_code[v] == "survived"
        )
    out = Path("reports/mutation")
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "scores.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    head = "| module | mutants | killed | survived | no tests | timeout | other | killed / judged |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(str(v) for v in r.values()) + " |" for r in rows]
    lines.append("")
    for module, names in survivors.items():
        lines.append(f"{module}: {len(names)} survivors")
        lines += [f"  - {n}" for n in names]
    (out / "scores.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[: len(rows) + 2]))
    print(f"survivors listed in {out / 'scores.md'}; `mutmut show NAME` shows one")


if __name__ == "__main__":
    main()
