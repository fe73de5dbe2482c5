"""Bad input raises panconvert.InputError naming the file (its attribute
path holds it); on_error="skip" returns the reject instead, as the CLI's
rejects.jsonl records it."""
import os
import shutil

import pytest

import panconvert


@pytest.fixture()
def damaged_chairs(chairs, tmp_path):
    """A copy of the FlyingChairs tree with one image truncated; returns
    (root, the damaged file's path relative to the root)."""
    root = str(tmp_path / "root")
    shutil.copytree(chairs[0], root)
    ds = panconvert.open("flyingchairs", root)
    relative = ds.describe(1)["source_paths"][0]
    path = os.path.join(root, relative)
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) // 2)
    return root, relative


def test_bad_sample_raises_input_error_naming_the_file(damaged_chairs):
    root, relative = damaged_chairs
    ds = panconvert.open("flyingchairs", root)
    assert ds[0]["key"] == ds.keys()[0]
    with pytest.raises(panconvert.InputError) as error:
        ds[1]
    assert relative in str(error.value)
    assert error.value.path.endswith(relative)
    assert not isinstance(error.value, ValueError)


def test_skip_returns_the_reject(damaged_chairs):
    root, relative = damaged_chairs
    ds = panconvert.open("flyingchairs", root, on_error="skip")
    result = ds[1]
    assert set(result) == {"key", "reject"} and result["key"] == ds.keys()[1]
    reject = result["reject"]
    assert reject["dataset"] == "flyingchairs" and relative in reject["reason"]
    assert relative in reject["source_paths"]
    assert "flow" in ds[0] and "flow" in ds[2]


def test_bad_root_and_bad_shards(tmp_path, chairs):
    missing = str(tmp_path / "missing")
    with pytest.raises(panconvert.InputError, match="missing"):
        panconvert.open("flyingchairs", missing)
    with pytest.raises(panconvert.InputError):
        panconvert.ShardDataset(missing)
    shards = str(tmp_path / "shards")
    shutil.copytree(chairs[1], shards)
    first = sorted(f for f in os.listdir(shards) if f.endswith(".tar"))[0]
    path = os.path.join(shards, first)
    with open(path, "r+b") as f:
        f.truncate(700)
    with pytest.raises(panconvert.InputError) as error:
        list(panconvert.ShardDataset(shards))
    assert first in str(error.value)
    with pytest.raises(ValueError, match="on_error"):
        panconvert.open("flyingchairs", chairs[0], on_error="ignore")
