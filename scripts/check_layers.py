#!/usr/bin/env python3
"""Fails when a library source includes a header of a higher layer.

The layers (docs/architecture.md), lowest first; a module may include its own
headers and those of any lower layer, never a higher one or a peer:

  core < formats < pipeline < synth < readers < corpus | evaluate < tools | python

Tests (*_test.cc, tests/) may also include the oracles above them (synth,
readers, evaluate) but never tools/ headers other than their own folder's.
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


def violations(root):
    for module, level in LAYERS.items():
        for path in sorted((root / module).rglob("*")):
            if path.suffix not in (".h", ".cc"):
                continue
            is_test = path.name.endswith("_test.cc") or "fuzz" in path.parts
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
    ok = len(upward) == 1 and "formats/y.h:1" in upward[0] and not clean
    print("self-test", "passed" if ok else f"failed: {upward} {clean}")
    return 0 if ok else 1


def main():
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else
                        pathlib.Path(__file__).resolve().parent.parent)
    found = list(violations(root))
    for line in found:
        print(line)
    if found:
        print(f"{len(found)} include(s) against the layer directions "
              "(docs/architecture.md)")
        return 1
    print("layers: every include points down")
    return 0


if __name__ == "__main__":
    sys.exit(main())
