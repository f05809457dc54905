"""JSON values as flat dotted keys: ``phases.positioning.final_error_px[0]``,
``scenario.true.right.focal_px[1]``. The names of a sweep's result columns and of a run's
configuration keys (``vslog.log.runs``), and what ``--where`` expressions name."""

from __future__ import annotations

from typing import Any


def flatten(d: Any, prefix: str = "", out: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every scalar of a JSON value, keyed by its dotted path (``phases.positioning.final_error_px[0]``).
    A list of strings (``notes``) becomes one string joined by "; ". (``out``: the dict filled, in
    place of one dict per level merged upwards.)"""
    out = {} if out is None else out
    if isinstance(d, dict):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, (dict, list)):
                flatten(v, key, out)
            else:  # a scalar: no call for it (a report holds hundreds)
                out[key] = v
    elif isinstance(d, list):
        if d and all(isinstance(x, str) for x in d):
            out[prefix] = "; ".join(d)
        elif not d:
            out[prefix] = None
        else:
            for i, v in enumerate(d):
                if isinstance(v, (dict, list)):
                    flatten(v, f"{prefix}[{i}]", out)
                else:
                    out[f"{prefix}[{i}]"] = v
    else:
        out[prefix] = d
    return out
