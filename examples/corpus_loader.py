#!/usr/bin/env python3
"""A PyTorch DataLoader over a panconvert corpus with weighted mixing.

With the Python module panconvert installed (docs/python.md), the stream is
panconvert.ShardDataset(DIR, stage=..., seed=...): the C++ shard reader and
decoders, the same mixing. Without it (or with --pure-python), the
pure-Python fallback below: it reads DIR/corpus.json, opens every dataset's
shards with the standard library (tarfile) and mixes datasets with the
per-stage probabilities of corpus.json (docs/tutorial_training.md); both
draw the same samples in the same order for a seed. Every sample is a dict of

    img0, img1  uint8 (H, W, 3), RGB (grey and RGBA sources converted)
    flow        float32 (H, W, 2), u then v, in pixels, (0, 0) where invalid
    valid       bool (H, W)
    meta        the sample's KEY.json;  key  the sample key

(torch tensors of these shapes once they pass through a DataLoader).

    python3 examples/corpus_loader.py /corpus --stage stage2 --batches 3

The fallback needs numpy and torch, and to decode images OpenCV (cv2) or Pillow (PIL),
whichever is installed (cv2 first). The kitti16 flow codec's 16-bit RGB PNG is
decoded with cv2 or, without it, with Pillow asked for the high and the low
bytes in turn (Pillow alone reduces 16-bit colour to 8 bits), else with the
small zlib + numpy PNG decoder below. A member that is missing or
does not decode raises ShardMemberError naming the shard and member; nothing
is ever passed on undecoded.
"""
import argparse
import io
import json
import os
import random
import struct
import tarfile
import zlib

import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset

try:
    import cv2  # optional, preferred when installed
except ImportError:
    cv2 = None
try:
    from PIL import Image  # optional, used when cv2 is absent
except ImportError:
    Image = None

try:
    import panconvert  # optional: the C++ reader (docs/python.md)
except ImportError:
    panconvert = None

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
IMAGE_MEMBERS = ("img0", "img1")


class ShardMemberError(ValueError):
    """A sample's member is missing or does not decode."""

    def __init__(self, shard, key, member, reason):
        super().__init__(f"{shard}: {key}.{member}: {reason}")


def read_shard(path):
    """Yields one dict per sample: shard, key and its members' bytes by
    extension ("img0.png" or .jpg / .ppm, "flow.npy", "json", ...)."""
    sample, key = None, None
    with tarfile.open(path, "r") as tar:
        for member in tar:
            if not member.isfile():
                raise ValueError(f"{path}: member {member.name} is not a file")
            k, _, field = member.name.partition(".")
            if k != key:
                if sample is not None:
                    yield sample
                sample, key = {"shard": path, "key": k, "members": {}}, k
            sample["members"][field] = tar.extractfile(member).read()
    if sample is not None:
        yield sample


def _unfilter_rows(raw, height, stride, bpp):
    """PNG scanline filters (None, Sub, Up, Average, Paeth) undone."""
    rows = np.frombuffer(raw, np.uint8).reshape(height, stride + 1)
    out = np.empty((height, stride), np.uint8)
    prev = np.zeros(stride, np.uint8)
    for y in range(height):
        kind, line = rows[y, 0], rows[y, 1:]
        if kind == 0:
            cur = line.copy()
        elif kind == 1:  # Sub: a running sum per byte lane, modulo 256
            cur = np.cumsum(line.reshape(-1, bpp), axis=0, dtype=np.uint8).reshape(-1)
        elif kind == 2:
            cur = line + prev
        elif kind in (3, 4):  # Average / Paeth depend on the byte to the left
            cur = bytearray(line.tobytes())
            up = prev.tobytes()
            for i in range(stride):
                a = cur[i - bpp] if i >= bpp else 0
                b = up[i]
                if kind == 3:
                    pred = (a + b) >> 1
                else:
                    c = up[i - bpp] if i >= bpp else 0
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[i] = (cur[i] + pred) & 255
            cur = np.frombuffer(bytes(cur), np.uint8)
        else:
            raise ValueError(f"unknown PNG filter type {kind} in row {y}")
        out[y] = cur
        prev = out[y]
    return out


def decode_png16(data):
    """A 16-bit, non-interlaced PNG (grey, grey+alpha, RGB, RGBA) -> uint16
    array (H, W, channels) in PNG channel order. ValueError when it is not."""
    if data[:8] != PNG_SIGNATURE:
        raise ValueError("not a PNG")
    pos, header, idat = 8, None, []
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if len(body) != length:
            raise ValueError("truncated PNG chunk")
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if header is None or not idat:
        raise ValueError("PNG without IHDR or IDAT")
    width, height, depth, color, _, _, interlace = header
    channels = {0: 1, 4: 2, 2: 3, 6: 4}.get(color)
    if depth != 16 or channels is None or interlace != 0:
        raise ValueError(f"not a 16-bit non-interlaced PNG (depth {depth}, "
                         f"colour type {color}, interlace {interlace})")
    bpp = 2 * channels
    raw = zlib.decompress(b"".join(idat))
    if len(raw) != height * (width * bpp + 1):
        raise ValueError("PNG image data has the wrong size")
    rows = _unfilter_rows(raw, height, width * bpp, bpp)
    return rows.view(">u2").reshape(height, width, channels).astype(np.uint16)


def _decode_png16_rgb_pillow(data):
    """A 16-bit RGB PNG through Pillow's C decoder, or None when Pillow cannot.

    Pillow opens it as 8-bit RGB from the samples' high bytes (raw mode
    RGB;16B); decoding the same data once more with raw mode RGB;16L yields the
    low bytes, and the two make the exact 16-bit values (the numpy decoder's
    result, ~50x faster: Paeth rows are a Python loop there)."""
    if Image is None:
        return None
    with Image.open(io.BytesIO(data)) as image:
        if image.format != "PNG" or len(image.tile) != 1 or image.tile[0][3] != "RGB;16B":
            return None
        high = np.asarray(image)
    with Image.open(io.BytesIO(data)) as image:
        image.tile = [tuple(image.tile[0][:3]) + ("RGB;16L",)]
        image.load()
        low = np.asarray(image)
    return (high.astype(np.uint16) << 8) | low


def _to_rgb8(array):
    """uint8/uint16 grey, grey+alpha, RGB or RGBA (H, W[, C]) -> uint8 RGB."""
    if array.dtype == np.uint16:
        array = (array >> 8).astype(np.uint8)  # as OpenCV's IMREAD_COLOR
    elif array.dtype != np.uint8:
        raise ValueError(f"unsupported pixel type {array.dtype}")
    if array.ndim == 2:
        array = array[:, :, None]
    channels = array.shape[2]
    if channels in (1, 2):  # grey (+ alpha)
        array = np.repeat(array[:, :, :1], 3, axis=2)
    elif channels == 4:  # RGBA: alpha dropped
        array = array[:, :, :3]
    elif channels != 3:
        raise ValueError(f"unsupported channel count {channels}")
    return np.ascontiguousarray(array)


def _decode_image(data):
    if cv2 is not None:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError("OpenCV cannot decode it")
        return np.ascontiguousarray(image[:, :, ::-1])
    if Image is None:
        raise ValueError("neither OpenCV (cv2) nor Pillow (PIL) is installed")
    with Image.open(io.BytesIO(data)) as image:
        image.load()
        if image.mode in ("I;16", "I;16B", "I;16L", "I"):
            return _to_rgb8(np.asarray(image).astype(np.uint16))
        if image.mode not in ("L", "LA", "RGB", "RGBA"):
            image = image.convert("RGBA" if "A" in image.getbands() else "RGB")
        return _to_rgb8(np.asarray(image))


def _decode_valid_png(data):
    if cv2 is not None:
        mask = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if mask is None:
            raise ValueError("OpenCV cannot decode it")
    elif Image is not None:
        with Image.open(io.BytesIO(data)) as image:
            mask = np.asarray(image)
    else:
        raise ValueError("neither OpenCV (cv2) nor Pillow (PIL) is installed")
    if mask.ndim != 2:
        raise ValueError(f"not a grey mask (shape {mask.shape})")
    return mask > 0


def _decode_kitti16(data):
    """KEY.flow.png (docs/shards.md): R, G = 64 u, 64 v + 32768, B = valid."""
    if cv2 is not None:
        png = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if png is None:
            raise ValueError("OpenCV cannot decode it")
        png = png[:, :, ::-1]  # OpenCV's BGR -> PNG order
    else:
        png = _decode_png16_rgb_pillow(data)
        if png is None:
            png = decode_png16(data)
    if png.ndim != 3 or png.shape[2] != 3 or png.dtype != np.uint16:
        raise ValueError("not a 16-bit RGB PNG")
    valid = png[:, :, 2] != 0
    flow = (png[:, :, :2].astype(np.float32) - 32768.0) / 64.0
    flow[~valid] = 0.0
    return flow, valid


def _member(sample, name):
    for field, data in sample["members"].items():
        if field == name or field.startswith(name + "."):
            return field, data
    raise ShardMemberError(sample["shard"], sample["key"], name,
                           f"missing (members: {', '.join(sorted(sample['members']))})")


def _decoded(sample, field, decoder):
    try:
        return decoder(sample["members"][field])
    except ShardMemberError:
        raise
    except Exception as e:  # any decoder failure names the member
        raise ShardMemberError(sample["shard"], sample["key"], field,
                               f"does not decode: {e}") from e


def _load_npy_flow(data):
    flow = np.load(io.BytesIO(data), allow_pickle=False)
    if flow.dtype != np.float32 or flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f"expected float32 (H, W, 2), got {flow.dtype} {flow.shape}")
    return flow


def decode(sample):
    """A read_shard() sample -> {key, meta, img0, img1, flow, valid} as numpy
    arrays (module docstring). ShardMemberError when a member is missing or
    does not decode or the sizes disagree."""
    out = {"key": sample["key"]}
    out["meta"] = _decoded(sample, _member(sample, "json")[0], json.loads)
    for name in IMAGE_MEMBERS:
        out[name] = _decoded(sample, _member(sample, name)[0], _decode_image)
    if "flow.png" in sample["members"]:
        out["flow"], out["valid"] = _decoded(sample, "flow.png", _decode_kitti16)
    else:
        out["flow"] = _decoded(sample, _member(sample, "flow.npy")[0], _load_npy_flow)
        out["valid"] = _decoded(sample, _member(sample, "valid.png")[0], _decode_valid_png)
    height, width = out["flow"].shape[:2]
    for name in ("img0", "valid"):
        if out[name].shape[:2] != (height, width):
            raise ShardMemberError(sample["shard"], sample["key"], name,
                                   f"size {out[name].shape[:2]} differs from the "
                                   f"flow's {(height, width)}")
    for name in ("img0", "img1", "flow", "valid"):  # torch wants writable arrays
        out[name] = np.require(out[name], requirements=["C", "W"])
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


def corpus_stream(root, stage, seed=0, pure_python=False):
    """The stage's endless weighted stream: panconvert.ShardDataset when the
    module imports (and not pure_python), else the WeightedCorpus fallback."""
    if panconvert is not None and not pure_python:
        return panconvert.ShardDataset(root, stage=stage, seed=seed)
    return WeightedCorpus(root, stage, seed=seed)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("corpus")
    parser.add_argument("--stage", default="stage2")
    parser.add_argument("--batches", type=int, default=2)
    parser.add_argument("--pure-python", action="store_true",
                        help="the fallback even when panconvert imports")
    args = parser.parse_args()
    stream = corpus_stream(args.corpus, args.stage, pure_python=args.pure_python)
    loader = DataLoader(stream, batch_size=None)
    counts = {}
    for i, sample in enumerate(loader):
        if i >= args.batches:
            break
        flow, valid = sample["flow"], sample["valid"]
        assert flow.shape[-1] == 2 and torch.isfinite(flow).all()
        assert valid.shape == flow.shape[:2] and valid.dtype == torch.bool
        assert sample["img0"].shape[-1] == 3 and sample["img0"].dtype == torch.uint8
        counts[sample["meta"]["dataset"]] = counts.get(sample["meta"]["dataset"], 0) + 1
    print(json.dumps({"samples": sum(counts.values()), "datasets": counts}, sort_keys=True))


if __name__ == "__main__":
    main()
