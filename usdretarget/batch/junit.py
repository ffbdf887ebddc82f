"""JUnit XML for CI servers: one ``testsuite`` "usdretarget", one ``testcase`` per shot, a ``failure`` element
(message: the first difference or the run's error; text: the differences) for each failed shot."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from usdretarget.batch.golden import GoldenCheck


def junit_xml(checks: list[GoldenCheck], seconds: dict[str, float], suite: str = "usdretarget") -> ET.ElementTree:
    """The JUnit document of ``checks``; ``seconds``: run time per shot name."""
    failures = sum(not c.ok for c in checks)
    root = ET.Element("testsuites", name=suite, tests=str(len(checks)), failures=str(failures), errors="0")
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(checks)), failures=str(failures), errors="0",
                       skipped="0", time=f"{sum(seconds.values()):.3f}")
    for c in checks:
        case = ET.SubElement(ts, "testcase", classname=f"{suite}.golden", name=c.name,
                             time=f"{seconds.get(c.name, 0.0):.3f}")
        if not c.ok:
            first = c.differences[0] if c.differences else c.message
            fail = ET.SubElement(case, "failure", message=first, type="GoldenMismatch" if c.n_differences else
                                 "RunFailed")
            fail.text = "\n".join([c.message, *c.differences]
                                  + ([f"... {c.n_lines - len(c.differences)} more"]
                                     if c.n_lines > len(c.differences) else []))
        elif c.message:
            ET.SubElement(case, "system-out").text = c.message
    ET.indent(root)
    return ET.ElementTree(root)


def write_junit(path: str | os.PathLike, checks: list[GoldenCheck], seconds: dict[str, float]) -> None:
    """Write :func:`junit_xml` to ``path`` (UTF-8, with an XML declaration)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    junit_xml(checks, seconds).write(path, encoding="utf-8", xml_declaration=True)
