"""The user's documentation stands on its own: it cites only files the repository holds."""

from __future__ import annotations

import fnmatch
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_user_documentation_cites_no_reference_document_users_do_not_have() -> None:
    pages = [REPO / "README.md", *(REPO / "docs").glob("*.md"), *(REPO / "fmus").glob("*/README.md"),
             *(REPO / "fmus").glob("*/*.mo"), REPO / "ci" / "README.md"]
    for page in pages:
        assert not re.search(r"REFERENCE(\.md)?\s*(§|section)", page.read_text()), page
    assert "docs/reference.md" in (REPO / "README.md").read_text() and (REPO / "docs" / "reference.md").is_file()


def test_every_repository_path_the_readme_links_exists() -> None:
    text = (REPO / "README.md").read_text()
    for link in re.findall(r"\]\(([^)#]+)\)", text):
        if "://" not in link:
            assert (REPO / link).exists(), f"README links {link}, which does not exist"


def test_gitignore_covers_the_output_folders_the_documented_commands_create() -> None:
    ignored = {line.strip().strip("/") for line in (REPO / ".gitignore").read_text().splitlines()
               if line.strip() and not line.startswith("#")}
    text = "\n".join(page.read_text() for page in [REPO / "README.md", *(REPO / "docs").glob("*.md")])
    created = set(re.findall(r"--out ([\w.-]+)", text)) | set(re.findall(r"--junit ([\w.-]+)/", text))
    created |= {"results"}  # every command's default folder is under it (results/run, results/sweep, ...)
    folders = {c.split("/")[0] for c in created if "." not in c.split("/")[0] and not c.isupper()}  # DIR: a placeholder
    assert folders <= ignored, f"add {sorted(folders - ignored)} to .gitignore"


def _ignored(path: str) -> bool:
    """Whether .gitignore leaves ``path`` (relative to the checkout) or a folder above it out of the repository."""
    patterns = [line.strip().rstrip("/") for line in (REPO / ".gitignore").read_text().splitlines()
                if line.strip() and not line.startswith(("#", "!"))]
    parts = path.strip("/").split("/")
    prefixes = ["/" + "/".join(parts[:n]) for n in range(1, len(parts) + 1)]
    return any(fnmatch.fnmatch(prefix, p) if p.startswith("/") else fnmatch.fnmatch(prefix.rsplit("/", 1)[1], p)
               for prefix in prefixes for p in patterns)


def test_every_repository_file_the_pages_name_exists() -> None:
    """A path such as `src/cosim/analysis/loops.py` in the README or a docs page names a file of the checkout
    (files that a build writes, which .gitignore lists, excepted)."""
    tops = "|".join(re.escape(p.name) for p in REPO.iterdir()
                    if p.is_dir() and p.name != ".git" and not _ignored(p.name))
    cited = re.compile(rf"`((?:{tops})/[\w./-]*[\w-]/?)`")
    missing = [(page.name, path) for page in [REPO / "README.md", *(REPO / "docs").glob("*.md")]
               for path in cited.findall(page.read_text()) if not (REPO / path).exists() and not _ignored(path)]
    assert not missing, f"pages name files that do not exist: {missing}"
