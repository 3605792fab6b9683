"""Rewrite the interpreter paths that the ROS 2 Jazzy wheels hard-code into their CMake export files.

The wheels are built in a manylinux container whose CPython lives under /opt/python/cp3XX-cp3XX; their
`share/*/cmake/*.cmake` files name its include dir and numpy's include dir, and CMake generation of any
interface package fails until those strings name this interpreter's paths instead.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILDER = re.compile(r"/opt/python/cp3\d+-cp3\d+(?:t)?/")


def fix(prefix: Path) -> int:
    include = sysconfig.get_paths()["include"]
    numpy_include = numpy.get_include()
    builder_numpy = re.compile(
        r"/opt/python/cp3\d+-cp3\d+t?/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include"
    )
    builder_include = re.compile(r"/opt/python/cp3\d+-cp3\d+t?/include/python3\.\d+t?")
    changed = 0
    for path in (prefix / "share").glob("*/cmake/*.cmake"):
        text = path.read_text(encoding="utf-8", errors="surrogateescape")
        if not BUILDER.search(text):
            continue
        new = builder_include.sub(include, builder_numpy.sub(numpy_include, text))
        if new != text:
            path.write_text(new, encoding="utf-8", errors="surrogateescape")
            changed += 1
    leftover = [
        p for p in (prefix / "share").glob("*/cmake/*.cmake") if BUILDER.search(p.read_text(errors="ignore"))
    ]
    for path in leftover:
        print(f"fix_cmake_paths: warning: unrecognised builder path left in {path}", file=sys.stderr)
    print(f"fix_cmake_paths: rewrote {changed} CMake file(s) under {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(fix(Path(sys.argv[1])))
