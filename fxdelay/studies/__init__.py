"""Studies: what is done with a configuration's trained stages, one module per study.

A study takes the stage cache (:class:`fxdelay.pipeline.Pipeline`: the markets, the
experts, the DIDA runs, trained or reused) and returns a frozen result that carries
its data, the files it writes and its report :class:`~fxdelay.studies.section.Section`.
Studies sit above the pipeline and below ``fxdelay.reports``: they compute, they never
draw or format a page (a section is data: words, tables, figure specifications), and
the page never calls back into them or into the cache.

The studies of a year report:

- :mod:`~fxdelay.studies.year`: the year's backtests (expert, naive expert, DIDA, the
  0-s imitator, references), the base of every other study, and the page's heading,
  equity, statistics and validation sections;
- :mod:`~fxdelay.studies.decomposition`: DIDA's margin in terms (a), (b), (c);
- :mod:`~fxdelay.studies.imitators`: every imitator with finished runs, side by side;
- :mod:`~fxdelay.studies.latency`: the cost of latency over a sweep of delays;
- :mod:`~fxdelay.studies.spreads`: spread sensitivity (retrained or replayed);
- :mod:`~fxdelay.studies.fill_models`: the configured fill model against the line;
- :mod:`~fxdelay.studies.heatmaps`: policy heatmaps.

Outside the report: :mod:`~fxdelay.studies.experts` (``fxdelay expert evaluate``).
The page's list and order is :data:`fxdelay.studies.report.SECTIONS`; a runner trains
the stages a report will read as one grid first (:func:`fxdelay.studies.report.plan`).

How to add a study with a report section (one new file, one line):

1. Write ``fxdelay/studies/<name>.py`` with a frozen dataclass holding the study's
   data and a ``section`` property returning a
   :class:`~fxdelay.studies.section.Section` (title, a small Jinja2 ``body``, its
   ``context``, the ``files`` it writes beside the page, its ``payload`` entries in
   ``stats.json``, the ``figures`` it wants drawn), and a report function
   ``<name>(cache, year, request) -> result | None`` (``year``: the
   :class:`~fxdelay.studies.year.YearResults`; ``request``: the
   :class:`~fxdelay.studies.report.YearRequest`; return None when the request does not
   ask for it). Read stages through ``cache`` only (``cache.expert(seed)``,
   ``cache.dida(seed, delay_s)``, ``cache.dida_table(run, year)``, ``cache.market(year)``).
2. Add the report function to :data:`fxdelay.studies.report.SECTIONS` where its
   section belongs on the page.

That is all the report needs: ``fxdelay.reports.write_year_report`` writes every
section's files and payload, draws its figures and renders its body. If the study
needs a setting the user chooses, put it in ``YearRequest.options`` (or a field of
``YearRequest``) and add the option to ``fxdelay/cli/backtest.py``. A study that adds
policies to the year's own table (so they get intervals and terms beside DIDA's)
writes a :data:`~fxdelay.studies.year.PolicySource` (``(cache, year, seed, market) ->
[Policy, ...]``, keys ``<kind>_seed<k>``) and adds it to
:data:`fxdelay.studies.report.POLICIES` (a new kind and its terms are
:data:`fxdelay.backtest.compare.KINDS` and ``TERMS`` entries).
A section that needs a new kind of figure adds a
:class:`~fxdelay.studies.section.Figure` subclass and its drawing in
``fxdelay/reports/figures.py``.
"""

from fxdelay.studies.report import SECTIONS, YearReport, YearRequest, year_report
from fxdelay.studies.section import DataFile, Figure, Section
from fxdelay.studies.year import Policy, YearResults, evaluate_year

__all__ = [
    "SECTIONS",
    "DataFile",
    "Figure",
    "Policy",
    "Section",
    "YearReport",
    "YearRequest",
    "YearResults",
    "evaluate_year",
    "year_report",
]
