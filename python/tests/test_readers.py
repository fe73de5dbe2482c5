"""panconvert.open() on every registry entry's synthetic tree equals the
shards the CLI wrote from the same tree, bit for bit; the registry listing."""
import io
import json
import os
import tarfile

import numpy as np
import pytest
from PIL import Image

import panconvert
from conftest import LIMIT, registry_names


def shard_members(folder):
    """key -> {extension: bytes} of every sample in a converted folder, in
    index order."""
    with open(os.path.join(folder, "index.json")) as f:
        index = json.load(f)
    samples = {}
    for shard in index["shardlist"]:
        with tarfile.open(os.path.join(folder, shard["url"])) as tar:
            for member in tar:
                key, _, ext = member.name.partition(".")
                samples.setdefault(key, {})[ext] = tar.extractfile(member).read()
    return samples


def member(members, prefix):
    (name,) = [n for n in members if n.startswith(prefix + ".")]
    return name, members[name]


def assert_same_array(a, b, what):
    assert a.dtype == b.dtype and a.shape == b.shape, (what, a.dtype, b.dtype, a.shape, b.shape)
    assert a.tobytes() == b.tobytes(), what


def test_datasets_lists_the_registry():
    listed = panconvert.datasets()
    names = [d["name"] for d in listed]
    assert len(names) == len(set(names)) >= 20
    for d in listed:
        assert d["tasks"] and set(d["tasks"]) <= {"flow", "stereo", "posed"}, d
        for option in d["options"]:
            assert option["kind"] in ("number", "integer", "path"), option
    hypersim = listed[names.index("hypersim")]
    assert "posed" in hypersim["tasks"]
    assert any(o["name"] == "min_overlap" for d in listed for o in d["options"])


@pytest.mark.parametrize("name", registry_names())
def test_open_equals_shards(converted, name):
    root, shards = converted[name]
    threads = len(os.listdir("/proc/self/task"))
    ds = panconvert.open(name, root, limit=LIMIT)
    members = shard_members(shards)
    shard_set = panconvert.ShardDataset(shards)
    from_shards = {s["key"]: s for s in shard_set}
    rejected = [k for k in ds.keys() if k not in members]
    assert not rejected, f"samples the CLI rejected: {rejected}"
    assert list(ds.keys()) == list(members) == list(from_shards)
    assert len(ds) == len(members) > 0
    for i, key in enumerate(ds.keys()):
        sample = ds[i]
        assert sample["key"] == key and ds.index(key) == i
        m = members[key]
        assert sample["meta"] == json.loads(m["json"])
        flow = np.load(io.BytesIO(m["flow.npy"]), allow_pickle=False)
        assert_same_array(sample["flow"], flow, f"{key}.flow")
        valid = np.asarray(Image.open(io.BytesIO(m["valid.png"]))) > 0
        assert_same_array(sample["valid"], valid, f"{key}.valid")
        shard_sample = from_shards[key]
        for field in ("img0", "img1", "flow", "valid"):
            assert_same_array(sample[field], shard_sample[field], f"{key}.{field}")
        assert shard_sample["meta"] == sample["meta"]
        for field in ("img0", "img1"):
            # An independent decoder where it decodes alike (8-bit PNG, PPM).
            ext, data = member(m, field)
            image = Image.open(io.BytesIO(data))
            if not ext.endswith(".jpg") and image.mode in ("RGB", "L", "RGBA"):
                expected = np.asarray(image.convert("RGB"))
                assert_same_array(sample[field], expected, f"{key}.{ext}")
        assert sample["img0"].shape[:2] == sample["flow"].shape[:2]
        assert sample["flow"].flags.c_contiguous and sample["flow"].flags.writeable
    assert ds[ds.keys()[-1]]["key"] == ds[-1]["key"]
    # Planning and converting started no thread (a forking DataLoader
    # inherits none); the fixture's pool threads may still be exiting.
    assert len(os.listdir("/proc/self/task")) <= threads


def test_open_options_reach_the_reader(chairs):
    root, _ = chairs
    everything = panconvert.open("flyingchairs", root)
    two = panconvert.open("flyingchairs", root, limit=2)
    assert len(two) == 2 and two.keys() == everything.keys()[:2]
    with pytest.raises(ValueError, match="no_such_option"):
        panconvert.open("flyingchairs", root, no_such_option=1)
    with pytest.raises(ValueError, match="split"):
        panconvert.open("flyingchairs", root, split="nonsense")
    with pytest.raises(ValueError, match="nonsense"):
        panconvert.open("nonsense", root)
    with pytest.raises(KeyError):
        everything["no_such_key"]
    with pytest.raises(IndexError):
        everything[len(everything)]
