"""What the end-to-end tests share: running the binary under test and
checking its exit code, one scratch folder per test class, sha256 of an
output tree, and the command line every test takes.

ctest runs each test as a script (`python3 tests/X_e2e_test.py --panconvert
BIN`), so Python puts this folder first on sys.path and `import e2e_util`
finds this file from any working directory.
"""

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

# The lock file of an output folder: its text is the running pid, so it is
# never part of what a run wrote.
LOCK = ".panconvert.lock"

# The panconvert binary under test (parse_arguments sets it).
PANCONVERT = None
# Whether `synth` may come from PANCONVERT_SYNTH_TOOL (parse_arguments).
_SYNTH_FROM_ENV = False


def tool_for(args):
    """The binary that runs `panconvert ARGS`: PANCONVERT, or for `synth` in a
    test that only writes its inputs with it, PANCONVERT_SYNTH_TOOL when set
    (a sanitizer run takes the optimised build for the ray caster and spends
    its time on the commands under test)."""
    if (_SYNTH_FROM_ENV and args and args[0] == "synth"
            and os.environ.get("PANCONVERT_SYNTH_TOOL")):
        return os.environ["PANCONVERT_SYNTH_TOOL"]
    return PANCONVERT


def run_process(*argv, expect=0, timeout=600, name=None, **kwargs):
    """Runs ARGV capturing its text output; AssertionError with the ends of
    stdout and stderr when the exit code is not EXPECT (None: any). NAME is
    what the message calls the command (default: ARGV); env=, preexec_fn=
    and the like pass to subprocess.run."""
    argv = list(map(str, argv))
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=timeout,
                          **kwargs)
    if expect is not None and proc.returncode != expect:
        raise AssertionError(
            f"{name or ' '.join(argv)}: exit {proc.returncode}, expected {expect}"
            f"\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}")
    return proc


def run(*args, expect=0, timeout=600, **kwargs):
    """`panconvert ARGS`, checked as run_process checks it."""
    return run_process(tool_for(args), *args, expect=expect, timeout=timeout,
                       name="panconvert " + " ".join(map(str, args)), **kwargs)


def tree_hashes(root):
    """{path relative to root: sha256} of every file below root but the lock."""
    out = {}
    for folder, _, files in os.walk(root):
        for name in files:
            if name == LOCK:
                continue
            path = os.path.join(folder, name)
            with open(path, "rb") as f:
                out[os.path.relpath(path, root)] = hashlib.sha256(f.read()).hexdigest()
    return out


def synth_datasets(folder, names, seed):
    """`panconvert synth NAME` into FOLDER/NAME for each name; returns the
    environment in which a recipe's ${PANCONVERT_DATA}/NAME roots are those."""
    for name in names:
        run("synth", name, "--out", os.path.join(folder, name), "--seed", seed)
    return dict(os.environ, PANCONVERT_DATA=folder)


def flyingchairs_args(root, out, *extra, threads, shard_samples=50):
    """The arguments of `panconvert flyingchairs` from ROOT to OUT with a JSON
    summary on stdout and no progress."""
    return ["flyingchairs", "--root", root, "--out", out, "--threads", threads,
            "--shard-samples", shard_samples, "--progress", "none", "--json", *extra]


class ScratchTestCase(unittest.TestCase):
    """A test class whose tests share one scratch folder, cls.tmp: made by
    setUpClass (a subclass's calls super().setUpClass() first), removed after
    the last test, and also when the subclass's setUpClass fails."""

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        stem = os.path.basename(sys.modules[cls.__module__].__file__)
        stem = stem.removesuffix(".py").removesuffix("_test")
        cls.tmp = tempfile.mkdtemp(prefix=f"panconvert_{stem}_")
        cls.addClassCleanup(shutil.rmtree, cls.tmp, ignore_errors=True)

    def fresh(self, name):
        """cls.tmp/NAME, removed first when an earlier test left it."""
        path = os.path.join(self.tmp, name)
        shutil.rmtree(path, ignore_errors=True)
        return path


def parse_arguments(parser=None, binary=True, synth_from_env=False):
    """The test's command line: --panconvert BIN (sets PANCONVERT; not with
    binary=False) and what PARSER declares; returns (args, the rest for
    unittest). synth_from_env: the test writes its inputs with `synth` and
    does not test it, so tool_for may take it from PANCONVERT_SYNTH_TOOL."""
    global PANCONVERT, _SYNTH_FROM_ENV
    parser = parser or argparse.ArgumentParser()
    if binary:
        parser.add_argument("--panconvert", required=True,
                            help="the panconvert binary to test")
    args, rest = parser.parse_known_args()
    if binary:
        PANCONVERT = os.path.abspath(args.panconvert)
    _SYNTH_FROM_ENV = synth_from_env
    return args, rest


def run_tests(rest):
    """unittest.main over the test script's cases, verbose."""
    unittest.main(module="__main__", argv=[sys.argv[0], *rest], verbosity=2)


def main(synth_from_env=False):
    """The main of a test script that takes only --panconvert."""
    _, rest = parse_arguments(synth_from_env=synth_from_env)
    run_tests(rest)
