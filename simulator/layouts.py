"""Where the cameras go and in which order they fire: hole layouts of the mount and firing orders.

Pure functions of hole indices and positions, with no configuration: :mod:`simulator.config` validates
names against these registries and :mod:`simulator.rig` / :mod:`simulator.timing` use them.

Layouts (CVPR04 §3.1: a 12×12 grid of holes at 33 mm pitch):

* ``stanford-52`` — the 52-camera high-speed layout, an 8×8 block with three holes left empty at each
  corner (CVPR04 fig. 1; 251 mm maximum separation);
* ``grid`` — all holes of a rows × cols sub-grid (:func:`grid_holes`).

Firing orders (positions are the rig's camera centres):

* ``row-major`` — holes in reading order;
* ``adjacent`` — a serpentine through the rows of holes, so consecutive cameras
  are neighbours (≤ one diagonal pitch, 47 mm at 33 mm pitch: CVPR04 §3.3, fig. 3);
* ``distant`` — greedy farthest-next, so consecutive cameras are far apart (the
  paper's suggestion for detecting off-plane motion with optical flow).
"""

from __future__ import annotations

import numpy as np

__all__ = ["RIG_PRESETS", "grid_holes", "FIRING_ORDERS", "firing_order"]


def _corner_cut_8x8() -> list[tuple[int, int]]:
    """The paper's 52-camera layout: an 8×8 block minus three holes per corner."""
    holes = []
    for r in range(8):
        for c in range(8):
            rr, cc = min(r, 7 - r), min(c, 7 - c)
            if rr + cc >= 2:  # removes (0,0), (0,1), (1,0) at each corner
                holes.append((r, c))
    return holes


def grid_holes(rows: int, cols: int) -> list[tuple[int, int]]:
    """All holes of a ``rows × cols`` sub-grid, row-major."""
    return [(r, c) for r in range(rows) for c in range(cols)]


#: Named layouts: preset name → function returning (row, col) hole indices.
RIG_PRESETS = {
    "stanford-52": _corner_cut_8x8,
}


def _row_major(holes: np.ndarray, positions: np.ndarray) -> list[int]:
    return sorted(range(len(holes)), key=lambda i: (holes[i][0], holes[i][1]))


def _adjacent(holes: np.ndarray, positions: np.ndarray) -> list[int]:
    order = []
    for k, r in enumerate(sorted(set(holes[:, 0]))):
        row = [i for i in range(len(holes)) if holes[i][0] == r]
        row.sort(key=lambda i: holes[i][1], reverse=bool(k % 2))
        order += row
    return order


def _distant(holes: np.ndarray, positions: np.ndarray) -> list[int]:
    order = [int(_row_major(holes, positions)[0])]
    left = set(range(len(holes))) - set(order)
    while left:
        cand = sorted(left)
        d = np.linalg.norm(positions[cand] - positions[order[-1]], axis=1)
        nxt = cand[int(np.argmax(d))]
        order.append(nxt)
        left.remove(nxt)
    return order


FIRING_ORDERS = {"adjacent": _adjacent, "row-major": _row_major, "distant": _distant}


def firing_order(name: str, holes, positions_m) -> list[int]:
    """Camera indices in firing order (``order[k]`` fires k-th)."""
    return [int(i) for i in FIRING_ORDERS[name](np.asarray(holes), np.asarray(positions_m))]
