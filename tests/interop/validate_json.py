#!/usr/bin/env python3
"""Validates JSON documents against one of the tool's JSON Schemas with the third-party
`jsonschema` package (pinned in the venv), for tests/it/contracts.rs.

Usage: validate_json.py SCHEMA.json [--invalid] DOC.json...

Each DOC must validate (or, with --invalid, must be rejected). Also checks the contract rules a
schema cannot state: every `<stem>_ns` integer has a `<stem>_s` sibling, and no float carries
more than 15 significant digits (no arithmetic noise such as 6.800000000000001).
Prints one line per document; exits 1 on the first document that breaks its expectation.
"""

import json
import sys

import jsonschema


def noise(v, path, out):
    if isinstance(v, dict):
        for k, x in v.items():
            if k.endswith("_ns") and (x is None or isinstance(x, int)) and k[:-3] + "_s" not in v:
                out.append(f"{path}.{k} has no {k[:-3]}_s beside it")
            noise(x, f"{path}.{k}", out)
    elif isinstance(v, list):
        for i, x in enumerate(v):
            noise(x, f"{path}[{i}]", out)
    elif isinstance(v, float):
        digits = repr(v).lower().split("e")[0].replace("-", "").replace(".", "").lstrip("0")
        if len(digits) > 15:
            out.append(f"{path} = {v!r} carries float noise")


def main():
    args = sys.argv[1:]
    schema = json.load(open(args.pop(0)))
    invalid = "--invalid" in args
    docs = [a for a in args if a != "--invalid"]
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    validator = cls(schema)
    for path in docs:
        doc = json.load(open(path))
        errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.path))
        if invalid:
            if not errors:
                print(f"{path}: accepted, but should have been rejected")
                sys.exit(1)
            print(f"{path}: rejected as expected: {errors[0].message}")
            continue
        if errors:
            e = errors[0]
            print(f"{path}: invalid at /{'/'.join(map(str, e.path))}: {e.message}")
            sys.exit(1)
        problems = []
        noise(doc, "", problems)
        if problems:
            print(f"{path}: {problems[0]}")
            sys.exit(1)
        print(f"{path}: valid")


if __name__ == "__main__":
    main()
