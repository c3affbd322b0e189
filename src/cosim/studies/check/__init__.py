"""``cosim check``: run reference cases and compare them with their limits and golden results.

A reference case is one TOML file (see ``ci/README.md``): the run (the keys of ``cosim run --config``),
``[limits]`` on summary metrics and an optional ``[golden]`` section naming a golden time series in the
FMI Cross-Check layout and the band it is compared within (:mod:`cosim.studies.check.golden`).
"""

from cosim.studies.check.cases import (
                                       CHECK_KEYS,
                                       GOLDEN_KEYS,
                                       RUN_KEYS,
                                       TOLERANCE_KEYS,
                                       Case,
                                       Golden,
                                       Limit,
                                       SignalBand,
                                       discover_cases,
                                       load_case,
)
from cosim.studies.check.golden import BandResult, band_limits, compare_with_band
from cosim.studies.check.limits import (
                                       BAND_FLOOR_UM,
                                       BAND_FRACTION,
                                       SPREAD_FACTOR,
                                       LimitResult,
                                       band_line,
                                       check_limits,
                                       rewrite_limits,
                                       suggested_band,
                                       suggested_limit,
                                       suggested_limits_toml,
)
from cosim.studies.check.reports import format_table, junit_xml, markdown_summary
from cosim.studies.check.runs import CaseResult, default_jobs, run_case, run_cases
from cosim.studies.check.timeseries import decimate, read_timeseries, write_golden
from cosim.studies.check.units import format_metric
from cosim.studies.check.worst import METRIC_SIGNALS, WorstPoint, metric_signal, worst_point

__all__ = [
    "CHECK_KEYS", "GOLDEN_KEYS", "RUN_KEYS", "TOLERANCE_KEYS", "Case", "Golden", "Limit", "SignalBand", "discover_cases",
    "load_case", "BandResult",
    "band_limits", "compare_with_band", "BAND_FLOOR_UM", "BAND_FRACTION", "SPREAD_FACTOR",
    "LimitResult", "band_line", "check_limits", "rewrite_limits", "suggested_band", "suggested_limit", "suggested_limits_toml", "format_table",
    "junit_xml", "markdown_summary", "CaseResult", "default_jobs", "run_case", "run_cases", "decimate",
    "read_timeseries", "write_golden", "format_metric", "METRIC_SIGNALS", "WorstPoint", "metric_signal", "worst_point",
]
