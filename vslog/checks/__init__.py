"""CI checks: rules over report JSON (``vslog check``), JUnit XML, and step-aligned run
comparison (``vslog compare``). Independent of where the numbers come from: the rules take a
plain dict, the comparison plain arrays."""

from .compare import (
    DEFAULT_TOLERANCES,
    Comparison,
    FieldDiff,
    MetaChange,
    Tolerance,
    compare_arrays,
    compare_runs,
    diff_metadata,
)
from .junit import RunVerdicts, junit_xml, write_junit
from .rules import OPS, REDUCTIONS, Rule, RuleError, RuleResult, evaluate, load_rules, lookup, parse_rules

__all__ = [
    "DEFAULT_TOLERANCES", "Comparison", "FieldDiff", "MetaChange", "Tolerance", "compare_arrays", "compare_runs",
    "diff_metadata", "RunVerdicts", "junit_xml", "write_junit", "OPS", "REDUCTIONS", "Rule", "RuleError",
    "RuleResult", "evaluate", "load_rules", "lookup", "parse_rules",
]
