"""Whether a report is of a whole run: the built-in rule 0 of ``vslog check``.

A truncated log (a killed run: no summary, no footer) or a run that stopped early (features
lost, interrupted) holds fewer steps than configured; every number of its report is about a
shorter run than the rules were written for, so the check fails it unless the rules file
says ``allow_partial = true``.

The report says it in ``completeness`` ("complete", "truncated", "stopped_early") and
``stopped_reason``; older reports are judged from ``truncated``, ``stopped_reason`` and the
phases' ``complete`` flags (fewer steps in the log than configured).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from .rules import Rule, RuleResult

COMPLETE = "complete"
KINDS = (COMPLETE, "truncated", "stopped_early")

RULE = Rule(index=0, key="completeness", op="==", value=COMPLETE, name="the run is complete",
            why="a truncated or stopped-early run is not the experiment the rules judge "
                "(allow_partial = true in the rules file accepts it)")


def completeness(report: dict[str, Any]) -> tuple[str, str | None]:
    """``(completeness, stopped_reason)`` of a report JSON."""
    reason = report.get("stopped_reason")
    reason = str(reason) if reason not in (None, "") else None
    kind = report.get("completeness")
    if kind in KINDS:
        return str(kind), reason
    if report.get("truncated"):
        return "truncated", reason
    if reason is not None:
        return "stopped_early", reason
    phases = report.get("phases")
    if isinstance(phases, dict) and any(isinstance(p, dict) and p.get("complete") is False for p in phases.values()):
        return "stopped_early", None
    return COMPLETE, None


def _expected_steps(report: dict[str, Any]) -> int | None:
    cfg = report.get("config")
    if not isinstance(cfg, dict):
        return None
    try:
        return int(cfg["positioning_steps"]) + int(cfg["secondary_steps"])
    except (KeyError, TypeError, ValueError):
        return None


def completeness_result(report: dict[str, Any], allow_partial: bool = False) -> RuleResult:
    """Rule 0 on one report: pass when complete, fail when partial.

    Args:
        report: the report JSON.
        allow_partial: a partial run passes too, the message saying what was accepted.
    """
    rule = replace(RULE, name="the run is complete, or partial and allowed") if allow_partial else RULE
    kind, reason = completeness(report)
    if kind == COMPLETE:
        return RuleResult(rule, "pass", kind)
    steps, expected = report.get("steps"), _expected_steps(report)
    what = ("the log is truncated (the run was killed or crashed before closing it)" if kind == "truncated"
            else "the run stopped early" + (f" ({reason})" if reason else ""))
    message = what
    if isinstance(steps, int):
        message += f": {steps} of {expected} steps" if expected else f": {steps} steps"
    if allow_partial:
        return RuleResult(rule, "pass", kind, message + "; accepted: the rules say allow_partial = true")
    return RuleResult(rule, "fail", kind, message)
