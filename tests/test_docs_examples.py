"""The Python examples of the README and of docs/python.md run as written, and the site's configuration lists
every page (a page left out of the navigation would not be found)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"


def python_blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


@pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")
@pytest.mark.parametrize("page", ["README.md", "docs/index.md", "docs/python.md"])
def test_the_python_examples_run(page: str, tmp_path: Path, monkeypatch) -> None:
    blocks = python_blocks(ROOT / page)
    assert blocks, f"{page} has no python example"
    monkeypatch.chdir(tmp_path)  # what the examples write stays here; fmus/ as in a checkout
    (tmp_path / "fmus").symlink_to(ROOT / "fmus")
    (tmp_path / "ident").mkdir()
    namespace: dict = {"__name__": "docs_example"}
    for block in blocks:  # one session: later blocks use the names of earlier ones
        exec(compile(block, f"{page} example", "exec"), namespace)
    import matplotlib.pyplot as plt

    plt.close("all")


def test_the_site_navigation_lists_every_page() -> None:
    text = (ROOT / "mkdocs.yml").read_text()
    listed = set(re.findall(r":\s*([\w./-]+\.md)\s*$", text, flags=re.M))
    pages = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert pages == listed, f"pages not in mkdocs.yml's nav: {sorted(pages - listed)}; missing: {sorted(listed - pages)}"


def test_the_tutorial_is_committed_without_outputs() -> None:
    notebook = json.loads((ROOT / "docs" / "tutorial.ipynb").read_text())
    code = [cell for cell in notebook["cells"] if cell["cell_type"] == "code"]
    assert code and all(not cell["outputs"] and cell["execution_count"] is None for cell in code)
    assert "tutorial.ipynb" in (ROOT / ".ci" / "run").read_text()
