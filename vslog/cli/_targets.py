"""``--target`` of ``vslog run`` and ``vslog bench``: the markers, and the desired features they give."""

from __future__ import annotations

from collections.abc import Sequence

from vslog.errors import BadInput


def load_run_target(name_or_path: str, scenario, s_star: Sequence[float]):
    """The target and the desired features ``s*`` (4k,) it gives (from the one-point ``s_star``),
    checked before the run: every marker in view of the true cameras at the start and of the
    nominal ones at the desired pose (:mod:`vslog.target`)."""
    from vslog.target import TargetError, check_in_view, load_target

    try:
        target = load_target(name_or_path)
        if target.k > 1 or target.points_o().any():
            check_in_view(target, scenario.true, target.points_e(scenario.object_in_e), "at the start")
        desired = target.desired_features(scenario.nominal, s_star)
    except TargetError as exc:
        raise BadInput(str(exc)) from None
    return target, desired
