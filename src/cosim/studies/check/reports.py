"""Reports of a check: the plain-text table, JUnit XML and a Markdown job summary."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Sequence

from cosim.studies.check.runs import CaseResult
from cosim.studies.check.units import difference_text, format_metric, metric_label


def _rows(results: Sequence[CaseResult]) -> list[tuple[str, str, str, str, str]]:
    """(case, check, measured, limit, result) rows of the table."""
    rows = []
    for r in results:
        if r.error is not None:
            rows.append((r.name, "run", "-", "-", "ERROR"))
        for check in r.limits:
            bounds = []
            if check.limit.max is not None:
                bounds.append(f"<= {format_metric(check.metric, check.limit.max)}")
            if check.limit.min is not None:
                bounds.append(f">= {format_metric(check.metric, check.limit.min)}")
            rows.append((r.name, metric_label(check.metric), format_metric(check.metric, check.measured), ", ".join(bounds),
                         "pass" if check.passed else "FAIL"))
        for band in r.golden:
            measured = f"{difference_text(band.max_difference, band.signal)} max diff"
            limit = f"±{difference_text(band.value_tolerance, band.signal)}, ±{band.time_tolerance_s * 1e3:g} ms"
            rows.append((r.name, f"golden {band.signal}", measured, limit, "pass" if band.passed else "FAIL"))
        if r.golden_updated:
            rows.append((r.name, "golden", "-", "-", "updated"))
    return rows


def format_table(results: Sequence[CaseResult]) -> str:
    """The plain-text table printed by ``cosim check``, then the failures' details."""
    header = ("case", "check", "measured", "limit", "result")
    rows = [header, *_rows(results)]
    widths = [max(len(row[k]) for row in rows) for k in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    for r in results:
        if not r.passed:
            lines.append("")
            lines.append(f"FAILED {r.name} ({r.path}):")
            lines += [f"  {m}" for m in r.failure_messages()]
    for r in results:
        if r.passed and r.warnings:  # passed, but the run said something (docs/run-health.md)
            lines.append("")
            lines.append(f"WARNINGS {r.name} ({r.path}):")
            lines += [f"  {w}" for w in r.warnings]
    failed = sum(not r.passed for r in results)
    lines.append("")
    lines.append(f"{len(results) - failed} of {len(results)} cases passed" + (f", {failed} failed" if failed else ""))
    return "\n".join(lines)


def junit_xml(results: Sequence[CaseResult], suite_name: str = "cosim check") -> str:
    """JUnit XML: one ``<testcase>`` per case; failures and errors carry their messages."""
    failures = sum(r.error is None and not r.passed for r in results)
    errors = sum(r.error is not None for r in results)
    total_s = sum(r.wall_time_s for r in results)
    suites = ET.Element("testsuites", name=suite_name, tests=str(len(results)), failures=str(failures),
                        errors=str(errors), time=f"{total_s:.3f}")
    suite = ET.SubElement(suites, "testsuite", name=suite_name, tests=str(len(results)), failures=str(failures),
                          errors=str(errors), skipped="0", time=f"{total_s:.3f}")
    for r in results:
        case = ET.SubElement(suite, "testcase", classname="cosim.studies.check", name=r.name, file=r.path,
                             time=f"{r.wall_time_s:.3f}")
        details = "\n".join(r.failure_messages())
        if r.error is not None:
            ET.SubElement(case, "error", message=r.error.splitlines()[0], type="CaseError").text = details
        elif not r.passed:
            first = next(m for m in r.failure_messages())
            ET.SubElement(case, "failure", message=first, type="CheckFailed").text = details
        ET.SubElement(case, "system-out").text = format_table([r])
    ET.indent(suites)
    return ET.tostring(suites, encoding="unicode", xml_declaration=True) + "\n"


def markdown_summary(results: Sequence[CaseResult]) -> str:
    """A Markdown report for a CI job summary: one line per case, then every check and the failures."""
    failed = [r for r in results if not r.passed]
    lines = [f"## cosim check: {len(results) - len(failed)} of {len(results)} cases passed"
             + (f", {len(failed)} failed" if failed else ""), ""]
    lines += ["| case | result | contour error mean | contour error max | tracking error mean | time |",
              "|---|---|---|---|---|---|"]
    for r in results:
        measured = {c.metric: c.measured for c in r.limits}
        status = "pass" if r.passed else ("**ERROR**" if r.error else "**FAIL**")
        cells = [format_metric(m, measured.get(m)) for m in
                 ("contour_error_mean_mm", "contour_error_max_mm", "tracking_error_mean_mm")]
        lines.append(f"| `{r.name}` | {status} | {' | '.join(cells)} | {r.wall_time_s:.1f} s |")
    for r in failed:
        lines += ["", f"### {r.name} failed", ""]
        lines += [f"- {m.splitlines()[0]}" for m in r.failure_messages()]
    lines += ["", "<details><summary>all checks</summary>", "",
              "| case | check | measured | limit | result |", "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in _rows(results)]
    lines += ["", "</details>", ""]
    return "\n".join(lines)
