"""JUnit XML of rule verdicts: one ``<testsuite>`` per run, one ``<testcase>`` per rule.

The dialect is the common one (Jenkins, GitLab, GitHub reporter actions all read it):
``<failure message=... type=...>`` for a failed rule, ``<skipped message=...>`` for a rule
that is for another law or calibration.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from .rules import RuleResult


@dataclass
class RunVerdicts:
    """The verdicts of every rule on one run.

    Attributes:
        name: how the run is shown (its path).
        law: the run's law.
        results: the verdicts, in the rules' order.
        time_s: the time taken to get its report and check it, s (JUnit's ``time``).
        properties: JUnit properties of its test suite (besides ``law``).
    """

    name: str
    law: str
    results: list[RuleResult]
    time_s: float = 0.0
    properties: dict[str, str] = field(default_factory=dict)

    @property
    def failures(self) -> int:
        return sum(r.status == "fail" for r in self.results)

    @property
    def skipped(self) -> int:
        return sum(r.status in ("skip", "n/a") for r in self.results)

    @property
    def not_available(self) -> int:
        return sum(r.status == "n/a" for r in self.results)

    @property
    def passed(self) -> bool:
        return self.failures == 0


def _safe_name(text: str) -> str:
    """A classname part without dots (reporters split classnames on dots into packages)."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def junit_xml(runs: list[RunVerdicts], suite_name: str = "vslog check") -> str:
    """The JUnit XML document, as text (UTF-8, with an XML declaration)."""
    root = ET.Element("testsuites", name=suite_name, tests=str(sum(len(r.results) for r in runs)),
                      failures=str(sum(r.failures for r in runs)), errors="0",
                      skipped=str(sum(r.skipped for r in runs)), time=f"{sum(r.time_s for r in runs):.3f}")
    for run in runs:
        suite = ET.SubElement(root, "testsuite", name=f"{run.name} ({run.law})", tests=str(len(run.results)),
                              failures=str(run.failures), errors="0", skipped=str(run.skipped),
                              time=f"{run.time_s:.3f}")
        props = ET.SubElement(suite, "properties")
        for k, v in {"law": run.law, **run.properties}.items():
            ET.SubElement(props, "property", name=k, value=str(v))
        stem = _safe_name(Path(run.name).stem)  # runs/stacked_mono.mcap: the law already names it
        classname = f"vslog.check.{stem}" if run.law in stem else f"vslog.check.{stem}_{run.law}"
        for res in run.results:
            case = ET.SubElement(suite, "testcase", classname=classname,
                                 name=f"rule {res.rule.index}: {res.rule.title}", time="0")
            if res.status == "fail":
                body = [res.message]
                if res.rule.why:
                    body.append(f"why: {res.rule.why}")
                failure = ET.SubElement(case, "failure", message=res.message, type="RuleFailed")
                failure.text = "\n".join(body)
            elif res.status in ("skip", "n/a"):
                ET.SubElement(case, "skipped", message=res.message)
            elif res.rule.why:
                out = ET.SubElement(case, "system-out")
                out.text = f"{res.rule.key} = {res.value!r} ({res.rule.bound}); why: {res.rule.why}"
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_junit(path: Path, runs: list[RunVerdicts]) -> None:
    """Write :func:`junit_xml` to ``path`` whole or not at all (its directory is created).

    Args:
        path: the XML file.
        runs: the verdicts, run by run.

    Raises:
        BadInput: a failed write, naming the path (:func:`vslog.outputs.write_text`).
    """
    from vslog.outputs import write_text

    write_text(path, junit_xml(runs))
