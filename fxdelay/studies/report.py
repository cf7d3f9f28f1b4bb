"""The year report: which studies it runs, in which order its sections appear.

:data:`SECTIONS` is the one list of the page. Each entry is a study's report
function ``(cache, year, request) -> result | None``: ``year`` is the test year's
:class:`~fxdelay.studies.year.YearResults` (every entry builds on it), ``request`` what
the user asked for (:class:`YearRequest`), and the result any frozen object with a
``section`` (None: nothing to show for this request). A new section is one such
function in its own module under ``fxdelay/studies/`` plus one line here. A report
function may carry ``stages(cache, request) -> list[Stage]``, the stages it will read,
so that a runner can train them with the rest of the grid (:func:`plan`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from fxdelay.common.errors import ConfigError
from fxdelay.pipeline import Pipeline, Stage
from fxdelay.runners import Runner
from fxdelay.studies import (
    decomposition,
    delayed_fqi,
    fill_models,
    heatmaps,
    imitators,
    latency,
    spreads,
)
from fxdelay.studies import year as year_study
from fxdelay.studies.section import Section


@dataclass(frozen=True)
class YearRequest:
    """What the user asked of a year report, besides the configuration.

    :param delays: the latency sweep's delays in seconds (none: no sweep).
    :param spreads: the spread table's spreads in pips (none: no table).
    :param spread_mode: ``retrain`` (experts and DIDA per spread) or ``replay`` (the
        year's policies replayed at each spread).
    :param options: more settings for studies added later, by name.
    """

    year: int
    delays: tuple[float, ...] = ()
    spreads: tuple[float, ...] = ()
    spread_mode: str = "retrain"
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.spread_mode not in spreads.MODES:
            raise ConfigError(
                f"spread mode {self.spread_mode!r} is not one of {', '.join(spreads.MODES)}"
            )
        object.__setattr__(self, "delays", tuple(float(d) for d in self.delays))
        object.__setattr__(self, "spreads", tuple(float(s) for s in self.spreads))


class StudyResult(Protocol):
    @property
    def section(self) -> Section: ...


Study = Callable[[Pipeline, year_study.YearResults, YearRequest], StudyResult | None]

#: The page, in order (see the module docstring).
SECTIONS: tuple[Study, ...] = (
    year_study.overview,
    decomposition.decomposition,
    year_study.equity,
    year_study.statistics,
    year_study.validation,
    imitators.imitators,
    latency.latency,
    spreads.spreads,
    fill_models.fill_models,
    heatmaps.heatmaps,
)


#: Policies every seed adds to the year's own table, after DIDA (and the 0-s imitator),
#: so they get their intervals, paired tests and terms beside DIDA's: each entry is a
#: :data:`~fxdelay.studies.year.PolicySource`, one line here per study that adds some.
POLICIES: tuple[year_study.PolicySource, ...] = (delayed_fqi.delayed_fqi_policies,)


@dataclass(frozen=True)
class YearReport:
    """A year's results and every study's result, by the study's name (the report
    function's ``__name__``), in page order."""

    year: year_study.YearResults
    studies: Mapping[str, StudyResult]

    @property
    def sections(self) -> tuple[Section, ...]:
        return tuple(r.section for r in self.studies.values())

    def get(self, name: str) -> Any:
        """The result of the study called ``name`` (None when it showed nothing)."""
        return self.studies.get(name)


def plan(
    cache: Pipeline,
    request: YearRequest,
    sections: Sequence[Study] | None = None,
    extra: Sequence[year_study.PolicySource] | None = None,
) -> list[Stage]:
    """Every stage the report reads that can be known up front: the year's own, and
    those of each study and policy source that declares them (a
    ``stages(cache, request)`` attribute of its function)."""
    out = year_study.year_stages(cache)
    studies = [
        *(SECTIONS if sections is None else sections),
        *(POLICIES if extra is None else extra),
    ]
    for study in studies:
        stages = getattr(study, "stages", None)
        if stages is not None:
            out += stages(cache, request)
    return out


def year_report(
    cache: Pipeline,
    request: YearRequest,
    sections: Sequence[Study] | None = None,
    extra: Sequence[year_study.PolicySource] | None = None,
    runner: Runner | None = None,
) -> YearReport:
    """Evaluate ``request.year`` on the cache with the policies of ``extra`` (default
    :data:`POLICIES`), then run every entry of ``sections`` (default :data:`SECTIONS`;
    both read at call time).

    With a ``runner``, the stages of :func:`plan` are first trained as one grid on it
    (a Ray cluster spreads the seeds x delays x spreads); without one, each stage is
    trained in this process when a study first reads it. Either way the stages are the
    same, so are the numbers."""
    if runner is not None:
        cache.train(plan(cache, request, sections, extra), runner)
    yr = year_study.evaluate_year(cache, request.year, POLICIES if extra is None else extra)
    out: dict[str, StudyResult] = {}
    for study in SECTIONS if sections is None else sections:
        res = study(cache, yr, request)
        if res is not None:
            out[study.__name__] = res
    return YearReport(yr, out)


__all__ = [
    "POLICIES",
    "SECTIONS",
    "Study",
    "StudyResult",
    "YearReport",
    "YearRequest",
    "plan",
    "year_report",
]
