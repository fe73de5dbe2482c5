"""Shared fixtures of the Python module's tests (ctest python/*): the
panconvert binary (PANCONVERT), synthetic native-layout trees written by
`panconvert synth` and their conversions by the CLI."""
import concurrent.futures
import os
import subprocess

import pytest

PANCONVERT = os.environ.get("PANCONVERT", "")
# Small trees: one sequence of two frames where the generator has them;
# --limit keeps every conversion and comparison short.
SYNTH_ARGS = ("--sequences", "1", "--frames", "2", "--seed", "3")
LIMIT = 3


def run(*args, expect=0):
    """`panconvert ARGS`; its completed process (fails unless exit `expect`)."""
    if not PANCONVERT:
        pytest.fail("PANCONVERT (the panconvert binary) is not set")
    done = subprocess.run([PANCONVERT, *args], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == expect, (args, done.returncode, done.stderr[-2000:])
    return done


def synth_and_convert(folder, name):
    """FOLDER/NAME/root (synth) and FOLDER/NAME/shards (converted, first
    LIMIT samples)."""
    root = os.path.join(folder, name, "root")
    shards = os.path.join(folder, name, "shards")
    run("synth", name, "--out", root, *SYNTH_ARGS)
    run(name, "--root", root, "--out", shards, "--limit", str(LIMIT),
        "--threads", "1", "--progress", "none")
    return root, shards


def registry_names():
    import panconvert
    return [d["name"] for d in panconvert.datasets() if d["synth"]]


@pytest.fixture(scope="session")
def converted(tmp_path_factory):
    """name -> (root, shards folder) for every registry entry with a
    generator, written two at a time."""
    folder = str(tmp_path_factory.mktemp("registry"))
    names = registry_names()
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        results = pool.map(lambda n: synth_and_convert(folder, n), names)
        return dict(zip(names, results))


@pytest.fixture(scope="session")
def chairs(tmp_path_factory):
    """A FlyingChairs tree of 10 pairs and its conversion (every sample, 3 per
    shard)."""
    folder = str(tmp_path_factory.mktemp("chairs"))
    root = os.path.join(folder, "root")
    shards = os.path.join(folder, "shards")
    run("synth", "flyingchairs", "--out", root, "--sequences", "5", "--frames", "2",
        "--seed", "3")
    run("flyingchairs", "--root", root, "--out", shards, "--shard-samples", "3",
        "--progress", "none")
    return root, shards


@pytest.fixture(scope="session")
def things(tmp_path_factory):
    """A FlyingThings3D tree and its conversion (first LIMIT samples)."""
    return synth_and_convert(str(tmp_path_factory.mktemp("things")), "flyingthings3d")


@pytest.fixture(scope="session")
def tartanair(tmp_path_factory):
    """A TartanAir tree (posed pairs: planar depth .npy, poses, K in meta)."""
    root = str(tmp_path_factory.mktemp("tartanair") / "root")
    run("synth", "tartanair", "--out", root, *SYNTH_ARGS)
    return root
