#!/usr/bin/env python3
"""Lists the non-test functions longer than N lines (default 100), longest first.

Usage: scripts/function_lengths.py [N]

A function is a definition that starts at column 0 (the project's layout: no indentation inside
namespaces) and runs to the next line that starts with "}". Lambdas count towards the function
that holds them; member functions defined inside a class body are not counted (they are short
accessors by the style's rule). Reads the files git tracks under the repository root.
"""
import os
import re
import subprocess
import sys

SKIP = ("namespace", "}", "#", "//", "struct", "class", "enum", "template", "using", "static_assert", "extern")


def functions(path):
    lines = open(path, encoding="utf-8", errors="replace").read().split("\n")
    i = 0
    while i < len(lines):
        line = lines[i]
        if line and not line[0].isspace() and not line.startswith(SKIP):
            j, signature = i, ""
            while j < len(lines) and j < i + 8:
                signature += lines[j]
                if lines[j].rstrip().endswith(("{", ";", "}")):
                    break
                j += 1
            head = signature.split("(")[0]
            if j < len(lines) and lines[j].rstrip().endswith("{") and "(" in signature and "=" not in head:
                k = j + 1
                while k < len(lines) and not lines[k].startswith("}"):
                    k += 1
                yield k - i + 1, i + 1, re.sub(r"\s+", " ", head).split(" ")[-1]
                i = k
        i += 1


def main():
    limit = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    root = subprocess.check_output(["git", "rev-parse", "--show-toplevel"]).decode().strip()
    os.chdir(root)
    files = subprocess.check_output(["git", "ls-files", "*.cc", "*.h"]).decode().split()
    found = []
    for f in files:
        if f.startswith("tests/"):
            continue
        for n, line, name in functions(f):
            if n > limit:
                found.append((n, f"{f}:{line}", name))
    for n, where, name in sorted(found, reverse=True):
        print(f"{n:5d}  {where}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
