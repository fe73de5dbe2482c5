#!/usr/bin/env python3
"""A PyTorch DataLoader over a panconvert corpus with weighted mixing.

Reads DIR/corpus.json, opens every dataset's shards with the standard library
(tarfile) + numpy + Pillow-free PNG/JPEG decoding through torchvision if
present, else OpenCV if present, and mixes datasets with the per-stage
probabilities of corpus.json (docs/tutorial_training.md).

    python3 examples/corpus_loader.py /corpus --stage stage2 --batches 3

Only the standard library, numpy and torch are required; images are decoded
with cv2 when available and returned as raw encoded bytes otherwise.
"""
import argparse
import io
import json
import os
import random
import tarfile

import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset

try:
    import cv2  # optional
except ImportError:  # pragma: no cover
    cv2 = None


def read_shard(path):
    """Yields one dict per sample: key, img0, img1 (bytes), flow, valid, meta."""
    sample, key = {}, None
    with tarfile.open(path, "r") as tar:
        for member in tar:
            if not member.isfile():
                raise ValueError(f"{path}: member {member.name} is not a file")
            k, _, field = member.name.partition(".")
            if key is not None and k != key:
                yield sample
                sample = {}
            key = k
            data = tar.extractfile(member).read()
            sample["key"] = k
            if field.startswith("img0."):
                sample["img0"] = data
            elif field.startswith("img1."):
                sample["img1"] = data
            elif field == "flow.npy":
                sample["flow"] = np.load(io.BytesIO(data))
            elif field == "valid.png":
                sample["valid_png"] = data
            elif field == "json":
                sample["meta"] = json.loads(data)
    if sample:
        yield sample


def decode(sample):
    out = {"key": sample["key"], "meta": sample["meta"]}
    flow = torch.from_numpy(sample["flow"].copy()).permute(2, 0, 1)  # (2, H, W)
    out["flow"] = flow
    if cv2 is not None:
        for name in ("img0", "img1"):
            image = cv2.imdecode(np.frombuffer(sample[name], np.uint8), cv2.IMREAD_COLOR)
            out[name] = torch.from_numpy(image[:, :, ::-1].copy()).permute(2, 0, 1)
        valid = cv2.imdecode(np.frombuffer(sample["valid_png"], np.uint8), cv2.IMREAD_UNCHANGED)
        out["valid"] = torch.from_numpy(valid > 0)
    else:
        out["img0"], out["img1"] = sample["img0"], sample["img1"]
    return out


class WeightedCorpus(IterableDataset):
    """Infinite stream: each draw picks a dataset with the stage's probability,
    then the next sample of that dataset's shuffled shard stream."""

    def __init__(self, root, stage, seed=0):
        super().__init__()
        with open(os.path.join(root, "corpus.json")) as f:
            corpus = json.load(f)
        self.root = root
        self.seed = seed
        probabilities = corpus["stages"][stage]["probability"]
        self.datasets = {d["name"]: [os.path.join(root, s["url"]) for s in d["shardlist"]]
                         for d in corpus["datasets"] if d["name"] in probabilities}
        self.names = sorted(n for n in self.datasets if self.datasets[n])
        self.weights = [probabilities[n] for n in self.names]

    def _stream(self, name, rng):
        shards = list(self.datasets[name])
        while True:
            rng.shuffle(shards)
            for shard in shards:
                yield from read_shard(shard)

    def __iter__(self):
        info = torch.utils.data.get_worker_info()
        rng = random.Random(self.seed + (info.id if info else 0))
        streams = {n: self._stream(n, rng) for n in self.names}
        while True:
            name = rng.choices(self.names, weights=self.weights)[0]
            yield decode(next(streams[name]))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("corpus")
    parser.add_argument("--stage", default="stage2")
    parser.add_argument("--batches", type=int, default=2)
    args = parser.parse_args()
    loader = DataLoader(WeightedCorpus(args.corpus, args.stage), batch_size=None)
    counts = {}
    for i, sample in enumerate(loader):
        if i >= args.batches:
            break
        flow = sample["flow"]
        assert flow.shape[0] == 2 and torch.isfinite(flow).all()
        counts[sample["meta"]["dataset"]] = counts.get(sample["meta"]["dataset"], 0) + 1
    print(json.dumps({"samples": sum(counts.values()), "datasets": counts}, sort_keys=True))


if __name__ == "__main__":
    main()
