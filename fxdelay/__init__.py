"""fxdelay: the cost of an execution delay to a learned trading policy, and DIDA to win it back.

Importing fxdelay changes nothing in the process: thread and OpenMP settings are made
explicitly where work is started (:func:`fxdelay.common.threads.passive_openmp`, called
first thing by the CLI).
"""

__version__ = "0.1.0"
