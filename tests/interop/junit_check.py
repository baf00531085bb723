"""Parses a JUnit XML file with the third-party `junitparser` and prints its test cases as
JSON: [{"suite", "name", "result": "passed"|"failure"|"error", "messages": [...]}].
Used by tests/it/audit.rs to check that the audit's JUnit is accepted by a real JUnit parser."""

import json
import sys

from junitparser import Error, Failure, JUnitXml

xml = JUnitXml.fromfile(sys.argv[1])
cases = []
for suite in xml:
    for case in suite:
        results = list(case.result)
        kind = "passed"
        if any(isinstance(r, Error) for r in results):
            kind = "error"
        elif any(isinstance(r, Failure) for r in results):
            kind = "failure"
        cases.append({"suite": suite.name, "name": case.name, "result": kind, "messages": [r.message for r in results]})
json.dump({"tests": xml.tests, "failures": xml.failures, "errors": xml.errors, "cases": cases}, sys.stdout)
