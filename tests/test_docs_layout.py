"""The layout table of docs/layout.md names every subpackage of src/cosim, and every path it names exists."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _layout_rows() -> set[str]:
    text = (ROOT / "docs" / "layout.md").read_text()
    return set(re.findall(r"^\| `([^`]+)` \|", text, flags=re.M))


def test_every_subpackage_has_one_row():
    packages = {f"src/cosim/{p.name}/" for p in (ROOT / "src" / "cosim").iterdir()
                if p.is_dir() and (p / "__init__.py").exists()}
    rows = _layout_rows()
    assert packages <= rows, f"subpackages missing from the layout table of docs/layout.md: {sorted(packages - rows)}"
    listed = {r for r in rows if r.startswith("src/cosim/") and r.endswith("/")}
    assert listed <= packages, f"the layout table of docs/layout.md lists folders that do not exist: {sorted(listed - packages)}"


def test_every_listed_path_exists():
    missing = [row for row in _layout_rows() if not (ROOT / row).exists()]
    assert not missing, f"docs/layout.md rows without a file or folder: {missing}"
