#!/usr/bin/env python3
"""Fails if the workbench's GUI code reaches into the command line.

The CLI (app/src/cli/) may call the GUI's loaders, never the other way round: a file of
app/src outside cli/, serve/ (the server, whose load run generates demos through the CLI),
bench/ (the workbench's benchmarks, run by `fpl bench`) and main.rs must not name the `cli` module (`crate::cli`, `fpl_app::cli`,
`super::cli`, `super::super::cli`). Prints each offending line.
"""
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "app", "src")
ALLOWED = ("cli", "serve", "bench")
PATTERN = re.compile(r"\b(crate|fpl_app|super)(::super)*::cli\b")


def main():
    bad = []
    for dirpath, _, files in os.walk(ROOT):
        rel_dir = os.path.relpath(dirpath, ROOT)
        top = rel_dir.split(os.sep)[0]
        if top in ALLOWED:
            continue
        for name in files:
            if not name.endswith(".rs"):
                continue
            rel = os.path.normpath(os.path.join(rel_dir, name))
            if rel in ("main.rs", "lib.rs"):
                continue
            with open(os.path.join(dirpath, name), encoding="utf-8") as f:
                for n, line in enumerate(f, 1):
                    if PATTERN.search(line.split("//")[0]):
                        bad.append(f"app/src/{rel}:{n}: {line.strip()}")
    if bad:
        print("GUI code must not import the CLI (app/src/cli/):")
        print("\n".join(bad))
        return 1
    print("app: no GUI file imports the CLI")
    return 0


if __name__ == "__main__":
    sys.exit(main())
