#!/usr/bin/env python3
"""Fails when a library source includes a header of a higher layer.

The layers (docs/architecture.md), lowest first; a module may include its own
headers and those of any lower layer, never a higher one or a peer:

  core < formats < pipeline < synth < readers < corpus | evaluate < tools | python

Tests (*_test.cc, tests/) may also include the oracles above them (synth,
readers, evaluate) but never tools/ headers other than their own folder's.

A seam header (foo_levels.h, foo_internal.h: the internal entry points that
take a kernel level or a read path as a parameter) is for foo's own sources,
tests, fuzzers and the benchmarks (tools/bench/) only: production code cannot
choose a variant.
"""
import pathlib
import re
import sys

LAYERS = {
    "core": 0,
    "formats": 1,
    "pipeline": 2,
    "synth": 3,
    "readers": 4,
    "corpus": 5,
    "evaluate": 5,
    "tools": 6,
    "python": 6,
}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([a-z_]+)/[^"]+"', re.M)
SEAM = re.compile(r'^\s*#\s*include\s+"(([a-z_]+/[a-z0-9_]+?)_(?:levels|internal)\.h)"',
                  re.M)


def is_test_source(path):
    return path.name.endswith("_test.cc") or "fuzz" in path.parts


def seam_violations(root):
    """Includes of a seam header from outside its concept, tests and benchmarks."""
    paths = [p for folder in [*LAYERS, "tests"] for p in (root / folder).rglob("*")]
    for path in sorted(paths):
        if path.suffix not in (".h", ".cc"):
            continue
        relative = path.relative_to(root).as_posix()
        if is_test_source(path) or relative.startswith(("tests/", "tools/bench/")):
            continue
        text = path.read_text(encoding="utf-8")
        for match in SEAM.finditer(text):
            header, concept = match.group(1), match.group(2)
            if relative == header or relative.startswith(concept):
                continue
            line = text[: match.start()].count("\n") + 1
            yield (f"{relative}:{line}: includes the seam header {header}, "
                   f"which only {concept}*, tests and tools/bench/ may include")


def violations(root):
    for module, level in LAYERS.items():
        for path in sorted((root / module).rglob("*")):
            if path.suffix not in (".h", ".cc"):
                continue
            is_test = is_test_source(path)
            for match in INCLUDE.finditer(path.read_text(encoding="utf-8")):
                target = match.group(1)
                if target not in LAYERS or target == module:
                    continue
                allowed = LAYERS[target] < level
                if is_test:
                    allowed = target != "tools"
                if not allowed:
                    line = path.read_text(encoding="utf-8")[: match.start()].count("\n") + 1
                    yield (f"{path.relative_to(root)}:{line}: {module}/ "
                           f"(layer {level}) includes {target}/ (layer "
                           f"{LAYERS[target]}): {match.group(0).strip()}")


def self_test():
    """The check fails on an upward include and passes without it."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        tree = pathlib.Path(tmp)
        (tree / "formats").mkdir()
        (tree / "readers").mkdir()
        (tree / "readers" / "x.h").write_text('#include "formats/y.h"\n')
        (tree / "formats" / "y.h").write_text('#include "readers/x.h"\n')
        upward = list(violations(tree))
        (tree / "formats" / "y.h").write_text('#include "core/z.h"\n')
        clean = list(violations(tree))
        (tree / "formats" / "z.cc").write_text('#include "core/k_levels.h"\n')
        (tree / "core").mkdir()
        (tree / "core" / "k_rows.cc").write_text('#include "core/k_levels.h"\n')
        (tree / "core" / "k_test.cc").write_text('#include "core/k_levels.h"\n')
        seam = list(seam_violations(tree))
    ok = (len(upward) == 1 and "formats/y.h:1" in upward[0] and not clean and
          len(seam) == 1 and "formats/z.cc:1" in seam[0])
    print("self-test", "passed" if ok else f"failed: {upward} {clean} {seam}")
    return 0 if ok else 1


def main():
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else
                        pathlib.Path(__file__).resolve().parent.parent)
    found = list(violations(root)) + list(seam_violations(root))
    for line in found:
        print(line)
    if found:
        print(f"{len(found)} include(s) against the layer directions or of a "
              "seam header (docs/architecture.md)")
        return 1
    print("layers: every include points down")
    return 0


if __name__ == "__main__":
    sys.exit(main())
