"""panconvert.ShardDataset: converted shards as an iterable dataset (a
torch.utils.data.IterableDataset when torch is installed), decoded by the
C++ shard reader, with a corpus stage's weighted mixing."""
import json
import os
import random

from panconvert import _core

try:
    from torch.utils.data import IterableDataset as _Base
    from torch.utils.data import get_worker_info as _worker_info
except ImportError:  # pragma: no cover (torch absent)
    _Base = object

    def _worker_info():
        return None


class ShardDataset(_Base):
    """The samples of a shard file, a converted folder (index.json) or a
    corpus (its folder or corpus.json).

    stage=None: every sample once, in index order (shuffle=True: shards and
    the samples within each shard in a random order of `seed`); with several
    DataLoader workers, shard i goes to worker i mod N, so each sample comes
    once per epoch. stage="stage2" (corpus only): an endless stream in
    which each draw picks a dataset with the stage's probability of
    corpus.json (w_d n_d / sum_e w_e n_e, docs/recipes.md), then the next
    sample of that dataset's stream (its shards reshuffled at every pass);
    worker k draws with seed + k.

    Samples are dicts as panconvert.open gives them ("key", "img0", "img1",
    "flow", "valid", "meta").
    """

    def __init__(self, path, stage=None, shuffle=False, seed=0):
        super().__init__()
        self.path = os.fspath(path)
        self.stage = stage
        self.shuffle = bool(shuffle)
        self.seed = int(seed)
        target = _core.resolve_shards(self.path)
        if target["kind"] == "shard":
            self.shards = {"": [target["path"]]}
        else:
            self.shards = {os.path.basename(os.path.normpath(folder)):
                           [s["path"] for s in _core.shard_index(folder)["shards"]]
                           for folder in target["datasets"]}
        self.weights = None
        if stage is not None:
            self.weights = self._stage_weights(target, stage)

    def _stage_weights(self, target, stage):
        if target["kind"] != "corpus":
            raise ValueError(f"stage: {self.path} is not a corpus (no corpus.json)")
        with open(os.path.join(target["path"], "corpus.json")) as f:
            stages = json.load(f).get("stages", {})
        if stage not in stages:
            raise ValueError(f"stage: {stage!r} is not in corpus.json "
                             f"(stages: {', '.join(sorted(stages))})")
        probability = stages[stage]["probability"]
        weights = {n: p for n, p in sorted(probability.items())
                   if p > 0 and self.shards.get(n)}
        if not weights:
            raise ValueError(f"stage: {stage!r} draws from no dataset with shards")
        return weights

    def __len__(self):
        """Samples of one pass (stage=None), from the indexes."""
        if self.weights is not None:
            raise TypeError("a stage's stream is endless")
        return sum(len(_core.Shard(p)) for paths in self.shards.values() for p in paths)

    def _samples(self, path, rng):
        shard = _core.Shard(path)
        keys = list(shard.keys())
        if rng is not None:
            rng.shuffle(keys)
        for key in keys:
            yield shard.get(key)

    def _one_pass(self, worker, workers):
        rng = random.Random(self.seed) if self.shuffle else None
        paths = [p for name in self.shards for p in self.shards[name]]
        if rng is not None:
            rng.shuffle(paths)
        for i, path in enumerate(paths):
            if i % workers == worker:
                yield from self._samples(path, rng)

    def _stream(self, name, rng):
        shards = list(self.shards[name])
        while True:
            rng.shuffle(shards)
            for path in shards:
                yield from self._samples(path, rng if self.shuffle else None)

    def _mixture(self, worker):
        rng = random.Random(self.seed + worker)
        names = list(self.weights)
        weights = [self.weights[n] for n in names]
        streams = {n: self._stream(n, rng) for n in names}
        while True:
            yield next(streams[rng.choices(names, weights=weights)[0]])

    def __iter__(self):
        info = _worker_info()
        worker, workers = (info.id, info.num_workers) if info else (0, 1)
        if self.weights is None:
            return self._one_pass(worker, workers)
        return self._mixture(worker)
