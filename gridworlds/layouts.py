"""ASCII maps: the named layouts and the parser that validates any map.

A map is a list of equal-length strings, ``#`` a wall and ``.`` a free cell, read row by row from the top. Every free
cell is a state. The outer border need not be walls: moving off the map is treated like moving into a wall.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

WALL = "#"
FREE = "."

# Sutton, Precup and Singh (1999), "Between MDPs and semi-MDPs", Fig. 2: four 5x5-ish rooms joined by four doorways,
# 104 free cells inside a 13x13 border.
FOUR_ROOMS: tuple[str, ...] = (
    "#############",
    "#.....#.....#",
    "#.....#.....#",
    "#...........#",
    "#.....#.....#",
    "#.....#.....#",
    "##.####.....#",
    "#.....###.###",
    "#.....#.....#",
    "#.....#.....#",
    "#...........#",
    "#.....#.....#",
    "#############",
)

# A small maze with dead ends and one long detour: greedy steps in (row, col) get stuck in several places.
MAZE: tuple[str, ...] = (
    "###########",
    "#.....#...#",
    "#.###.#.#.#",
    "#.#...#.#.#",
    "#.#.###.#.#",
    "#.#.....#.#",
    "#.#######.#",
    "#...#.....#",
    "###.#.###.#",
    "#.....#...#",
    "###########",
)


def open_layout(size: int = 5) -> tuple[str, ...]:
    """An open ``size x size`` room surrounded by walls (``size**2`` states)."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise ValueError(f"open layout: size must be a positive integer, got {size!r}")
    size = int(size)
    border = WALL * (size + 2)
    return (border, *[WALL + FREE * size + WALL for _ in range(size)], border)


NAMED_LAYOUTS = {"open": open_layout, "four_rooms": lambda: FOUR_ROOMS, "maze": lambda: MAZE}


def parse_map(layout: Sequence[str]) -> np.ndarray:
    """Validate an ASCII map and return its wall mask, shape ``(H, W)`` bool.

    Raises ``ValueError`` naming the row and column at fault for a character other than ``#`` and ``.``, and naming
    the row for a ragged map; also for an empty map or one without free cells.
    """
    if isinstance(layout, str):
        raise ValueError(
            "a map is a list of strings, one per row (e.g. ['#####', '#...#', '#####']), got a single string; "
            "use layout.splitlines() for a multi-line string"
        )
    try:
        rows = list(layout)
    except TypeError:
        raise ValueError(f"a map is a list of strings, got {type(layout).__name__}") from None
    if not rows:
        raise ValueError("a map needs at least one row, got an empty list")
    for r, row in enumerate(rows):
        if not isinstance(row, str):
            raise ValueError(f"map row {r} must be a string, got {type(row).__name__}: {row!r}")
    width = len(rows[0])
    if width == 0:
        raise ValueError("map row 0 is empty; every row needs at least one cell")
    for r, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(
                f"map row {r} has length {len(row)} but row 0 has length {width}; all rows must be equally long"
            )
        for c, ch in enumerate(row):
            if ch not in (WALL, FREE):
                raise ValueError(
                    f"map row {r}, column {c}: unexpected character {ch!r}; use '#' for a wall and '.' for a free cell"
                )
    walls = np.array([[ch == WALL for ch in row] for row in rows], dtype=bool)
    if walls.all():
        raise ValueError("the map has no free cell ('.'); it needs at least one state")
    return walls


def resolve_layout(layout: str | Sequence[str], size: int | None = None) -> tuple[str, ...]:
    """Turn a layout name or a map into the map's rows (validated)."""
    if isinstance(layout, str):
        if layout not in NAMED_LAYOUTS and layout and set(layout) <= {WALL, FREE, "\n"}:
            parse_map(layout)  # raises the "single string" error with its advice
        if layout not in NAMED_LAYOUTS:
            raise ValueError(
                f"unknown layout {layout!r}; expected one of {sorted(NAMED_LAYOUTS)} or a map as a list of strings"
            )
        if layout == "open":
            rows = open_layout(5 if size is None else size)
        else:
            if size is not None:
                raise ValueError(f"the size option only applies to the 'open' layout, not {layout!r}")
            rows = NAMED_LAYOUTS[layout]()
    else:
        if size is not None:
            raise ValueError("the size option only applies to the 'open' layout, not to a custom map")
        rows = tuple(layout)
    parse_map(rows)
    return tuple(rows)
