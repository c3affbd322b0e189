"""Execute a notebook in a kernel of this Python (CI: the tutorial must run); exit 1 if a cell fails.

Usage: python .ci/execute_notebook.py docs/tutorial.ipynb [TIMEOUT_S]. The notebook runs in its own folder and
nothing is written back to it (its outputs are not committed).
"""

import sys
import time
from pathlib import Path

import nbclient
import nbformat


def main(path: str, timeout_s: float = 600.0) -> int:
    notebook = nbformat.read(path, as_version=4)
    started = time.perf_counter()
    client = nbclient.NotebookClient(notebook, timeout=timeout_s, kernel_name="python3",
                                     resources={"metadata": {"path": str(Path(path).resolve().parent)}})
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as exc:
        print(f"{path}: a cell failed:\n{exc}", file=sys.stderr)
        return 1
    cells = sum(cell.cell_type == "code" for cell in notebook.cells)
    print(f"{path}: {cells} code cells executed in {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], *(float(a) for a in sys.argv[2:3])))
