"""panconvert datasets in torch's DataLoader: every sample exactly once with
2 workers, forked and spawned; pickling reopens; no TBB threads started by
a conversion (so that forking after use is safe)."""
import os
import pickle
import subprocess
import sys

import pytest

import panconvert

torch = pytest.importorskip("torch")
from torch.utils.data import DataLoader  # noqa: E402


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_dataloader_two_workers_yield_every_sample_once(chairs, context):
    root, _ = chairs
    ds = panconvert.open("flyingchairs", root)
    ds[0]  # the parent converts before forking: its state must not matter
    loader = DataLoader(ds, batch_size=None, num_workers=2,
                        multiprocessing_context=context)
    keys = []
    for sample in loader:
        assert sample["flow"].dtype == torch.float32
        assert sample["valid"].dtype == torch.bool
        assert sample["img0"].dtype == torch.uint8 and sample["img0"].shape[-1] == 3
        keys.append(sample["key"])
    assert sorted(keys) == sorted(ds.keys()) and len(keys) == len(set(keys))


def test_shard_dataset_two_workers_yield_every_sample_once(chairs):
    _, shards = chairs
    ds = panconvert.ShardDataset(shards, shuffle=True, seed=5)
    loader = DataLoader(ds, batch_size=None, num_workers=2)
    keys = [s["key"] for s in loader]
    expected = panconvert.open("flyingchairs", chairs[0]).keys()
    assert sorted(keys) == sorted(expected) and len(keys) == len(ds)


def test_pickle_reopens_from_name_root_and_options(chairs):
    root, _ = chairs
    ds = panconvert.open("flyingchairs", root, limit=3)
    copy = pickle.loads(pickle.dumps(ds))
    assert copy.keys() == ds.keys() and len(copy) == 3
    assert copy[1]["flow"].tobytes() == ds[1]["flow"].tobytes()


def test_a_conversion_starts_no_thread(chairs):
    # In a fresh interpreter: threads of the process before and after ds[0].
    code = (
        "import os, panconvert\n"
        "ds = panconvert.open('flyingchairs', %r)\n"
        "before = len(os.listdir('/proc/self/task'))\n"
        "ds[0]; ds[1]\n"
        "print(before, len(os.listdir('/proc/self/task')))\n" % chairs[0])
    done = subprocess.run([sys.executable, "-c", code], capture_output=True,
                          text=True, env=dict(os.environ), timeout=120)
    assert done.returncode == 0, done.stderr
    before, after = map(int, done.stdout.split())
    assert after == before, (before, after)
