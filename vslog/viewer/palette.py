"""Series colours of the viewer: one fixed colour per signal, the same in every plot and run.

A line's colour says which signal it is (u_l, T_x, rank W, σ2(L_sm), ...); which run or law it
belongs to is said by the tab or the column of the compare tab, never by the colour, so the two
columns of the compare tab colour the same signal alike. The lines of one plot all differ. The
one plot that holds several runs, W_z of every run, colours its lines by run (:func:`run_color`).
Rerun would otherwise pick a colour per entity path: different in every column.
"""

from __future__ import annotations

import zlib

RGB = tuple[int, int, int]

# Tableau 10: distinct on the viewer's dark background, and for most colour-blind readers
BLUE, ORANGE, GREEN, RED, PURPLE = (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)
BROWN, PINK, GRAY, OLIVE, CYAN = (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)
WHITE = (235, 235, 235)  # rank W, drawn thin over the wide line of rank L

_FEATURE = {"u_l": BLUE, "v_l": ORANGE, "u_r": GREEN, "v_r": RED}
_TWIST = {"T_x": BLUE, "T_y": ORANGE, "T_z": GREEN, "W_x": PURPLE, "W_y": BROWN, "W_z": RED}

#: signal name (as in the legend) -> colour
SIGNAL_COLOR: dict[str, RGB] = {
    **_FEATURE,
    **{f"{f} - {f}*": c for f, c in _FEATURE.items()},  # an error has its feature's colour
    **_TWIST,
    "z_hat": BLUE, "z_true": GRAY,
    # singular values: L_st cool, L_sm warm, so that the 8 lines of the recomputed plot differ
    **{f"σ{i}(L_st)": c for i, c in zip(range(1, 7), (BLUE, GREEN, PURPLE, CYAN, GRAY, OLIVE), strict=True)},
    **{f"σ{i}(L_sm)": c for i, c in zip(range(1, 7), (ORANGE, RED, BROWN, PINK, GRAY, OLIVE), strict=True)},
    **{f"σ{i}(L)": c for i, c in zip(range(1, 7), (BLUE, ORANGE, GREEN, RED, PURPLE, BROWN), strict=True)},
    "rank L_st": BLUE, "rank L_sm": ORANGE, "rank L": GREEN, "rank W": WHITE,
    "|v_ker|": GREEN, "|v_range|": RED,
    "v1": BLUE, "v2": ORANGE, "v3": GREEN,
    "θ1": BLUE, "θ2": ORANGE, "θ3": GREEN,
}

#: the W_z of each law in the all-runs plot (stacked mono: the roll; real stereo: none)
LAW_COLOR: dict[str, RGB] = {"stacked_mono": RED, "real_stereo": BLUE}
_OTHER_RUNS = (GREEN, PURPLE, ORANGE, CYAN, PINK, OLIVE, BROWN)


def color(name: str) -> RGB:
    """The colour of a signal; KeyError for a name without one (every series must have one)."""
    return SIGNAL_COLOR[name]


#: Tableau 20 (matplotlib's ``tab20``, whose even entries are Tableau 10): the report of many runs
#: colours its runs in the same order
_TAB20 = (BLUE, (174, 199, 232), ORANGE, (255, 187, 120), GREEN, (152, 223, 138), RED, (255, 152, 150), PURPLE,
          (197, 176, 213), BROWN, (196, 156, 148), PINK, (247, 182, 210), GRAY, (199, 199, 199), OLIVE,
          (219, 219, 141), CYAN, (158, 218, 229))
_TAB10 = (BLUE, ORANGE, GREEN, RED, PURPLE, BROWN, PINK, GRAY, OLIVE, CYAN)


def run_colors(n: int) -> list[RGB]:
    """One colour per run of ``n`` (the viewer of many runs: every view of a run draws it in its
    colour): Tableau 10 up to 10 runs, Tableau 20 up to 20, then hues evenly around the wheel."""
    if n <= 10:
        return list(_TAB10[:n])
    if n <= 20:
        return list(_TAB20[:n])
    import colorsys

    return [tuple(int(255 * c) for c in colorsys.hsv_to_rgb(i / n, 0.75, 0.9)) for i in range(n)]  # type: ignore[misc]


def run_color(root: str, law: str) -> RGB:
    """A run's colour in the all-runs plot: its law's, or (a second run of a law, ``<law>_<stem>``)
    one of the others, fixed by the root's name."""
    if root == law and law in LAW_COLOR:
        return LAW_COLOR[law]
    return _OTHER_RUNS[zlib.crc32(root.encode()) % len(_OTHER_RUNS)]
