"""The README is a front page whose two set-up commands are the ones CI and users run; the exit codes are listed in
docs/cli.md."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    blocks = re.findall(r"```sh\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    return [b.strip() for b in blocks[:2]]


def test_first_command_runs_the_canonical_circle():
    main_job, _ = readme_commands()
    assert main_job.endswith("cosim run --fmu fmus/xytable.fmu")
    assert "pip install" in main_job


def test_ci_runs_exactly_the_readme_test_command():
    _, test_command = readme_commands()
    assert "pytest" in test_command
    assert test_command in (ROOT / ".ci" / "run").read_text()


def test_the_exit_code_table_of_the_command_line_page_matches_the_code():
    from cosim.errors import EXIT_CODES

    text = (ROOT / "docs" / "cli.md").read_text().split("## Exit codes", 1)[1]
    rows = dict(re.findall(r"^\| (\d+) \| (.+?) \|$", text, flags=re.M))
    assert {int(k) for k in rows} == set(EXIT_CODES)


def test_the_readme_is_a_front_page_that_links_every_page_of_the_site():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250, "the README is a front page: move guide sections into docs/"
    nav_pages = set(re.findall(r":\s*([\w./-]+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), flags=re.M))
    linked = set(re.findall(r"\]\(docs/([\w./-]+\.md)[)#]", text))
    assert nav_pages - {"index.md"} <= linked, f"pages the README does not link: {sorted(nav_pages - {'index.md'} - linked)}"
