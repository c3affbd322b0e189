"""The stepping order of connected FMU instances, and which connections it makes one step late.

Instances are stepped one after the other (Gauss-Seidel): a connection from an instance stepped earlier
delivers the value at t + h, one from an instance stepped later the value at t (one step late). The order
is topological along the connections, so that forward paths carry no delay; inside a feedback loop the
connection left late is one whose source output does not depend directly on the source's inputs (a state
output, by the FMU's ``ModelStructure``), and among those the instance closest to the system's inputs
(fed by the controller, or by the system's input connectors) steps first. Ties keep the declared order.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence


@dataclasses.dataclass(frozen=True)
class Link:
    """A connection between instances: ``direct`` if the source output depends directly on its inputs."""

    source: str
    target: str
    direct: bool
    label: str


def stepping_order(names: Sequence[str], links: Sequence[Link], entries: Sequence[str]) -> list[str]:
    """The instances ``names`` in stepping order.

    Parameters
    ----------
    names : sequence of str
        The instances in declared order (the tie-break).
    links : sequence of Link
    entries : sequence of str
        The instances the system's inputs feed (distance 0 from the inputs).
    """
    distance = {n: (0 if n in entries else len(names) + 1) for n in names}
    frontier = [n for n in names if n in entries]
    while frontier:
        nxt = []
        for link in links:
            if link.source in frontier and distance[link.target] > distance[link.source] + 1:
                distance[link.target] = distance[link.source] + 1
                nxt.append(link.target)
        frontier = nxt
    rank = {n: (distance[n], k) for k, n in enumerate(names)}
    placed: list[str] = []
    left = list(names)
    while left:
        def waiting(name: str, strong_only: bool) -> bool:
            return any(l.target == name and l.source in left and l.source != name and (l.direct or not strong_only)
                       for l in links)

        ready = [n for n in left if not waiting(n, False)] or [n for n in left if not waiting(n, True)] or left
        chosen = min(ready, key=rank.__getitem__)
        placed.append(chosen)
        left.remove(chosen)
    return placed


def late_links(order: Sequence[str], links: Sequence[Link]) -> list[Link]:
    """The links that ``order`` delivers one step late (source stepped after target)."""
    position = {n: k for k, n in enumerate(order)}
    return [l for l in links if position[l.source] >= position[l.target]]


def direct_outputs(archive) -> set[str] | None:
    """The outputs of an FMU that depend directly on an input, by its ``ModelStructure``.

    An output without declared dependencies counts as depending on every input (FMI's default); ``None``
    for something that is not an FMU archive (every output then counts as direct).
    """
    md = getattr(archive, "model_description", None)
    outputs = getattr(md, "outputs", None)
    if outputs is None:
        return None
    inputs = {n for n, v in archive.variables.items() if v.causality == "input"}
    direct = {n for n, v in archive.variables.items() if v.causality == "output"}
    for unknown in outputs:
        if unknown.dependencies is not None and not any(d.name in inputs for d in unknown.dependencies):
            direct.discard(unknown.variable.name)
    return direct
