"""The README's speed table: blocks between markers, rewritten by the benchmarks' ``--readme`` option."""

from __future__ import annotations

import datetime
import os
import platform
import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def write_block(name: str, lines: list[str], command: str, load_before: float, load_after: float) -> None:
    """Replace the block ``name`` of README.md (between its markers) with ``lines`` and how they were measured."""
    begin, end = f"<!-- speed:{name} begin -->", f"<!-- speed:{name} end -->"
    text = README.read_text()
    if begin not in text or end not in text:
        sys.exit(f"README.md has no block {begin} ... {end}")
    stamp = (f"Measured {datetime.date.today().isoformat()} on {os.cpu_count()} cores ({platform.machine()}, Python "
             f"{platform.python_version()}), 1-minute load {load_before:.2f} before and {load_after:.2f} after, by "
             f"`{command.strip()}`.")
    block = "\n".join([begin, stamp, "", *lines, end])
    README.write_text(re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: block, text, flags=re.S))
    print(f"wrote the {name} block of {README}")
