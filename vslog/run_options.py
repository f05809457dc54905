"""The options of a run as files give them (a sweep's ``[run]``, an experiment's ``[run]``): each
``vslog run`` option that describes a run, by its long name with '-' written '_', with the check
its value must pass."""

from __future__ import annotations

import math
from typing import Any

from . import defaults


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def is_integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


#: ``[run]`` options: name -> (check, what it must be, a sweep's default; None: absent unless set).
#: Those of ``vslog run`` that describe a run (not where it is written or how it is shown).
RUN_OPTIONS: dict[str, tuple[Any, str, Any]] = {
    "law": (lambda v: isinstance(v, str) and v.strip() != "",
            "both, a law's name (real_stereo, stacked_mono, ibvs, an installed plug-in), MODULE:CLASS or FILE.py:CLASS",
            "both"),
    "calibration": (lambda v: isinstance(v, str) and v != "", "a scenario name or file", "rough"),
    "backend": (lambda v: v in ("kinematic", "robosuite"), "kinematic or robosuite", "kinematic"),
    "positioning_steps": (lambda v: is_integer(v) and 0 <= v <= defaults.MAX_STEPS, "an integer >= 0",
                          defaults.POSITIONING_STEPS),
    "secondary_steps": (lambda v: is_integer(v) and 0 <= v <= defaults.MAX_STEPS, "an integer >= 0",
                        defaults.SECONDARY_STEPS),
    "lambda": (lambda v: is_number(v) and v > 0, "a number > 0", defaults.LAMBDA),
    "gamma": (is_number, "a finite number", defaults.GAMMA),
    "s_star": (lambda v: isinstance(v, list) and len(v) == 4 and all(is_number(x) for x in v), "4 numbers",
               list(defaults.S_STAR_PX)),
    "interaction": (lambda v: v in ("desired", "current", "mean"), "desired, current or mean", "desired"),
    "depth": (lambda v: v in ("estimated", "true", "desired") or (is_number(v) and v > 0),
              "estimated, true, desired or a depth in metres > 0", "estimated"),
    "seed": (lambda v: is_integer(v) and v >= 0, "an integer >= 0", 0),
    "feature_noise": (lambda v: is_number(v) and v >= 0, "a number >= 0 (px)", 0.0),
    "images": (lambda v: v in ("jpeg", "png", "raw", "none"), "jpeg, png, raw or none", "none"),
    "image_every": (lambda v: is_integer(v) and v >= 1, "an integer >= 1", 1),
    "jpeg_quality": (lambda v: is_integer(v) and 1 <= v <= 100, "an integer in 1..100", 90),
    "gain": (lambda v: (is_number(v) and v > 0) or (isinstance(v, str) and v.startswith("adaptive:")),
             "a number > 0 or \"adaptive:L0,LINF,SLOPE0\"", None),
    "period": (lambda v: is_number(v) and v > 0, "a number of seconds > 0", None),
    "integration": (lambda v: v in ("exact", "first_order"), "exact or first_order", None),
    "stop_sumsq": (lambda v: is_number(v) and v > 0, "a number > 0", None),
    "stop_px": (lambda v: is_number(v) and v > 0, "a number > 0 (px)", None),
    "target": (lambda v: isinstance(v, str) and v != "", "a target name or file", None),
    "feature": (lambda v: v in ("centroid", "bbox_center"), "centroid or bbox_center", None),
    # a sweep's runs start from an experiment file's settings (its rig, target, poses, [run])
    "experiment": (lambda v: isinstance(v, str) and v != "", "an experiment name or file", None),
    # ViSP's task options (docs/laws.md)
    "projector": (lambda v: v in ("classic", "large"), "classic or large", None),
    "projector_switch": (lambda v: isinstance(v, list) and len(v) == 2 and all(is_number(x) for x in v)
                         and 0 <= v[0] < v[1], "two numbers 0 <= e0 < e1", None),
    "pinv_threshold": (lambda v: is_number(v) and 0 < v < 1, "a number in (0, 1)", None),
    "joint_limit_avoidance": (lambda v: isinstance(v, bool), "true or false (robosuite backend)", None),
    "jla_rho": (lambda v: is_number(v) and 0 < v < 0.5, "a number in (0, 0.5)", None),
    "jla_rho1": (lambda v: is_number(v) and 0 < v <= 1, "a number in (0, 1]", None),
    "jla_lambda_tune": (lambda v: is_number(v) and v >= 0, "a number >= 0", None),
}
