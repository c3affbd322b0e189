"""The table of trajectory kinds in docs/cli.md and keys is the one the code accepts (generated from the spec table).

After changing ``cosim.trajectories.spec.KEYS`` or a shape's defaults, regenerate it with
``python tests/test_docs_trajectories.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "cli.md"
START, END = "<!-- trajectory-keys:start -->", "<!-- trajectory-keys:end -->"


def _generated() -> str:
    from cosim.trajectories.spec import keys_markdown

    return f"{START}\n\n{keys_markdown()}\n{END}"


def _block(text: str) -> str:
    head, sep, rest = text.partition(START)
    assert sep, f"docs/cli.md has no {START} marker"
    return START + rest.split(END, 1)[0] + END


def test_the_page_lists_every_trajectory_kind_and_key_with_units_and_defaults() -> None:
    assert _block(PAGE.read_text()) == _generated(), (
        "docs/cli.md's trajectory table is out of date: run `python tests/test_docs_trajectories.py`")


@pytest.mark.parametrize("kind", ["circle", "line", "square", "rectangle", "star", "eight"])
def test_every_default_in_the_table_is_the_one_a_run_uses(kind: str) -> None:
    """A spec naming every key at its documented default builds the trajectory that naming one key builds.

    (A bare ``circle`` is the canonical circle, which has no jerk limit: docs/cli.md says so.)
    """
    from cosim.trajectories import from_spec
    from cosim.trajectories.spec import KEYS, key_default

    keys = {k: key_default(kind, k) for k in KEYS[kind] if k not in ("x1", "y1")}
    spec = f"{kind}:" + ",".join(f"{k}={v}" for k, v in keys.items())
    explicit, bare = from_spec(spec).describe(), from_spec(f"{kind}:dwell={keys['dwell']}").describe()
    for d in (explicit, bare):
        d.pop("spec", None)
    assert explicit == bare


def test_the_bare_circle_is_the_canonical_circle_the_page_describes() -> None:
    from cosim.trajectories import canonical_circle, from_spec

    d = from_spec("circle").describe()
    assert d == {**canonical_circle().describe(), "spec": "circle"}
    assert (d["radius_m"], d["feed_m_s"], d["accel_m_s2"], d["jerk_m_s3"], d["dwell_s"]) == (0.02, 0.05, 1.0, None, 0.2)
    assert "A bare `circle` is the canonical circle (no jerk limit)" in PAGE.read_text()


if __name__ == "__main__":
    text = PAGE.read_text()
    PAGE.write_text(text.replace(_block(text), _generated()))
    sys.exit(0)
