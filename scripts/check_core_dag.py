#!/usr/bin/env python3
"""Fails if fpl-core's top-level modules import each other in a cycle.

An edge A -> B is any `crate::B` path (in `use` lines, braces included, or in code) inside
core/src/A.rs or core/src/A/. A file's test module (from a `#[cfg(test)]` line followed by
`mod tests` to the end of the file), and a module's tests in a file of their own (`tests.rs`),
are left out: tests may reach across. Prints the modules
of every cycle and one path through it.
"""
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "core", "src")


def top_modules():
    mods = set()
    for name in os.listdir(ROOT):
        if name.endswith(".rs") and name != "lib.rs":
            mods.add(name[:-3])
        elif os.path.isdir(os.path.join(ROOT, name)):
            mods.add(name)
    return mods


def without_tests(src):
    m = re.search(r"^#\[cfg\(test\)\]\s*\n\s*(pub(\(crate\))?\s+)?mod tests\b", src, re.M)
    return src[: m.start()] if m else src


def edges(mods):
    out = {m: {} for m in mods}
    for dirpath, _, files in os.walk(ROOT):
        for f in files:
            if not f.endswith(".rs") or f == "tests.rs":
                continue
            path = os.path.join(dirpath, f)
            rel = os.path.relpath(path, ROOT)
            top = rel.split(os.sep)[0]
            top = top[:-3] if top.endswith(".rs") else top
            if top not in mods:
                continue
            src = without_tests(open(path, encoding="utf-8").read())
            names = re.findall(r"crate::(\w+)", src)
            for group in re.findall(r"crate::\{([^}]*)\}", src):
                names += re.findall(r"(?:^|[,{\s])(\w+)", group)
            for n in names:
                if n in mods and n != top:
                    out[top].setdefault(n, rel)
    return out


def cycles(graph):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def main():
    mods = top_modules()
    graph = edges(mods)
    bad = cycles(graph)
    if not bad:
        print(f"check_core_dag: fpl-core's {len(mods)} top-level modules form a DAG")
        return 0
    for comp in bad:
        print(f"check_core_dag: import cycle among {', '.join(comp)}:", file=sys.stderr)
        for a in comp:
            for b in sorted(graph[a]):
                if b in comp:
                    print(f"  {a} -> {b} (first in core/src/{graph[a][b]})", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
