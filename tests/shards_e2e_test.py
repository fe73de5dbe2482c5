#!/usr/bin/env python3
"""End-to-end tests of the shard pipeline (docs/shards.md, DESIGN.md §3).

Run with Debian's python3 (python3-numpy; python3-torch and python3-h5py for
the consumer tests, which skip with a message when those imports fail):

    python3 tests/shards_e2e_test.py --tool build/tests/shard_pipeline_tool

What it proves:
  * 1 and 2 threads give byte-identical files (every file of the folder);
  * a run killed with SIGKILL at random points never leaves a published file
    that differs from the uninterrupted run's, and a rerun completes to
    byte-identical files;
  * verify (exit 4) names a truncated shard and a shard with a flipped byte;
  * a torch DataLoader with 2 workers reads the tar shards with the standard
    library's tarfile (npy and kitti16 codecs) and the HDF5 shards with h5py,
    and every decoded array matches what the C++ side wrote.
"""

import argparse
import hashlib
import io
import json
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import tarfile
import time
import zlib

import numpy as np

import e2e_util
from e2e_util import run_process, tree_hashes

TOOL = None
SAMPLES = 30
SHARD_SAMPLES = 4


def run_tool(*args, check=True):
    return run_process(TOOL, *args, expect=0 if check else None, timeout=None)


def convert(out, threads=1, extra=(), dump=None):
    args = ["run", "--out", out, "--samples", SAMPLES, "--shard-samples", SHARD_SAMPLES,
            "--threads", threads, *extra]
    if dump:
        args += ["--dump", dump]
    return run_tool(*args)


def decode_png(data):
    """Minimal PNG decoder (8/16-bit gray, RGB, RGBA; non-interlaced) -> ndarray."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, header = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
        pos += 12 + length
    width, height, depth, color, _, _, interlace = header
    assert interlace == 0 and depth in (8, 16)
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[color]
    bpp = channels * depth // 8
    stride = width * bpp
    raw = zlib.decompress(idat)
    out = bytearray(height * stride)
    prev = bytearray(stride)
    for y in range(height):
        filt = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        if filt == 1:
            for i in range(bpp, stride):
                line[i] = (line[i] + line[i - bpp]) & 255
        elif filt == 2:
            for i in range(stride):
                line[i] = (line[i] + prev[i]) & 255
        elif filt == 3:
            for i in range(stride):
                left = line[i - bpp] if i >= bpp else 0
                line[i] = (line[i] + ((left + prev[i]) >> 1)) & 255
        elif filt == 4:
            for i in range(stride):
                a = line[i - bpp] if i >= bpp else 0
                b = prev[i]
                c = prev[i - bpp] if i >= bpp else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pred) & 255
        out[y * stride:(y + 1) * stride] = line
        prev = line
    dtype = np.uint8 if depth == 8 else np.dtype(">u2")
    array = np.frombuffer(bytes(out), dtype=dtype).reshape(height, width, channels)
    array = array.astype(np.uint8 if depth == 8 else np.uint16)
    return array[:, :, 0] if channels == 1 else array


def image_ext(members, which):
    """The extension of the one KEY.img0 / KEY.img1 member (docs/shards.md)."""
    found = [e for e in ("png", "jpg", "ppm") if f"{which}.{e}" in members]
    assert len(found) == 1, (which, sorted(members))
    return found[0]


def sha(array):
    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()


class TarShardDataset:
    """Map-style dataset over WebDataset tar shards, read with tarfile only.

    The tar files are opened lazily in each DataLoader worker (handles are not
    shared across processes)."""

    def __init__(self, folder):
        with open(os.path.join(folder, "index.json")) as f:
            index = json.load(f)
        self.folder = folder
        self.items = []  # (url, key)
        for shard in index["shardlist"]:
            with tarfile.open(os.path.join(folder, shard["url"]), "r:") as tar:
                keys = []
                for member in tar.getmembers():
                    key = member.name.split(".", 1)[0]
                    if not keys or keys[-1] != key:
                        keys.append(key)
            assert len(keys) == shard["nsamples"], (shard, len(keys))
            self.items += [(shard["url"], key) for key in keys]
        self._open = {}

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        url, key = self.items[i]
        if url not in self._open:
            self._open[url] = tarfile.open(os.path.join(self.folder, url), "r:")
        tar = self._open[url]
        members = {m.name.split(".", 1)[1]: tar.extractfile(m).read()
                   for m in tar.getmembers() if m.name.split(".", 1)[0] == key}
        out = {"key": key, "meta": json.loads(members["json"])}
        img0_ext = image_ext(members, "img0")
        img1_ext = image_ext(members, "img1")
        img0 = members["img0." + img0_ext]
        out["img0_sha256"] = hashlib.sha256(img0).hexdigest()
        out["img1_sha256"] = hashlib.sha256(members["img1." + img1_ext]).hexdigest()
        out["img0"] = decode_png(img0) if img0_ext == "png" else None
        if "flow.npy" in members:
            out["flow"] = np.load(io.BytesIO(members["flow.npy"]), allow_pickle=False)
            out["valid"] = decode_png(members["valid.png"])
        else:  # kitti16: R = 64 u + 2^15, G = 64 v + 2^15, B = valid
            png = decode_png(members["flow.png"]).astype(np.float32)
            valid = png[:, :, 2] != 0
            flow = np.stack([(png[:, :, 0] - 32768.0) / 64.0, (png[:, :, 1] - 32768.0) / 64.0], -1)
            out["flow"] = np.where(valid[:, :, None], flow, 0.0).astype(np.float32)
            out["valid"] = np.where(valid, 255, 0).astype(np.uint8)
        out["worker"] = _worker_id()
        return out


class Hdf5ShardDataset:
    """Map-style dataset over HDF5 shards, read with plain h5py (lazily)."""

    def __init__(self, folder):
        import h5py
        with open(os.path.join(folder, "index.json")) as f:
            index = json.load(f)
        self.folder = folder
        self.items = []
        for shard in index["shardlist"]:
            with h5py.File(os.path.join(folder, shard["url"]), "r") as f:
                keys = [k.decode() if isinstance(k, bytes) else k for k in f["keys"][()]]
            assert len(keys) == shard["nsamples"]
            self.items += [(shard["url"], i, key) for i, key in enumerate(keys)]
        self._open = {}

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        import h5py
        url, row, key = self.items[i]
        if url not in self._open:
            self._open[url] = h5py.File(os.path.join(self.folder, url), "r")
        f = self._open[url]
        img0 = f["img0"][row].tobytes()
        meta = f["meta"][row]
        return {"key": key,
                "meta": json.loads(meta.decode() if isinstance(meta, bytes) else meta),
                "img0_sha256": hashlib.sha256(img0).hexdigest(),
                "img1_sha256": hashlib.sha256(f["img1"][row].tobytes()).hexdigest(),
                "img0": decode_png(img0),
                "flow": f["flow"][key][()],
                "valid": f["valid"][key][()],
                "worker": _worker_id()}


def _worker_id():
    import torch.utils.data
    info = torch.utils.data.get_worker_info()
    return -1 if info is None else info.id


class ShardsEndToEnd(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.reference = os.path.join(cls.tmp, "reference")
        cls.dump_path = os.path.join(cls.tmp, "dump.json")
        convert(cls.reference, threads=1, dump=cls.dump_path)
        with open(cls.dump_path) as f:
            cls.dump = json.load(f)
        cls.reference_hashes = tree_hashes(cls.reference)

    def test_layout_index_and_rejects(self):
        names = sorted(self.reference_hashes)
        shards = [n for n in names if n.endswith(".tar")]
        self.assertEqual(len(shards), (SAMPLES + SHARD_SAMPLES - 1) // SHARD_SAMPLES)
        self.assertIn("index.json", names)
        self.assertIn("plan.json", names)
        self.assertIn("rejects.jsonl", names)
        self.assertFalse([n for n in names if ".tmp-" in n])
        with open(os.path.join(self.reference, "index.json")) as f:
            index = json.load(f)
        self.assertEqual(index["wids_version"], 1)
        self.assertEqual([s["url"] for s in index["shardlist"]], shards)
        written = len(self.dump["samples"])
        self.assertEqual(sum(s["nsamples"] for s in index["shardlist"]), written)
        self.assertNotIn("threads", json.dumps(index["options"]))
        for shard in index["shardlist"]:
            with open(os.path.join(self.reference, shard["url"]), "rb") as f:
                data = f.read()
            self.assertEqual(len(data), shard["bytes"])
            self.assertEqual(hashlib.sha256(data).hexdigest(), shard["sha256"])
        with open(os.path.join(self.reference, "rejects.jsonl")) as f:
            rejects = [json.loads(line) for line in f]
        self.assertEqual(len(rejects) + written, SAMPLES)  # nothing disappears
        self.assertEqual(index["num_rejects"], len(rejects))
        for reject in rejects:
            self.assertIn("truncated", reject["reason"])
            self.assertTrue(reject["source_paths"])
        totals = sum(d["samples"] for d in index["datasets"].values())
        self.assertEqual(totals, written)
        # Deterministic tar headers, fixed member order.
        with tarfile.open(os.path.join(self.reference, shards[0]), "r:") as tar:
            members = tar.getmembers()
            self.assertEqual(tar.getmembers()[0].name.split(".", 1)[1], "img0.png")
            for m in members:
                self.assertEqual((m.mtime, m.uid, m.gid, m.mode, m.uname, m.gname),
                                 (0, 0, 0, 0o644, "", ""))
                self.assertTrue(m.isreg())
            order = [m.name.split(".", 1)[1].split(".")[0] for m in members[:5]]
            self.assertEqual(order, ["img0", "img1", "flow", "valid", "json"])

    def test_thread_count_does_not_change_bytes(self):
        two = self.fresh("two_threads")
        convert(two, threads=2)
        self.assertEqual(tree_hashes(two), self.reference_hashes)

    def test_kill_and_resume_is_byte_identical(self):
        rng = random.Random(1234)
        deadline = time.monotonic() + 120
        trials = 0
        killed_mid_run = 0
        partial = 0  # kills after some but not all shards were published
        mid_shard = 0  # kills that left a shard's temporary file behind
        total_shards = (SAMPLES + SHARD_SAMPLES - 1) // SHARD_SAMPLES
        # At least 8 trials; more (up to 30, time-bounded) until kills have
        # landed both between shards and inside one.
        while trials < 30 and (trials < 8 or time.monotonic() < deadline):
            if trials >= 8 and killed_mid_run >= 3 and partial >= 1 and mid_shard >= 1:
                break
            trials += 1
            out = self.fresh(f"killed_{trials}")
            threads = rng.choice([1, 2])
            proc = subprocess.Popen(
                [TOOL, "run", "--out", out, "--samples", str(SAMPLES), "--shard-samples",
                 str(SHARD_SAMPLES), "--threads", str(threads), "--slow-ms", "25"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(0.02, 0.9 if threads == 1 else 0.5))
            proc.send_signal(signal.SIGKILL)
            code = proc.wait()
            if code == -signal.SIGKILL:
                killed_mid_run += 1
            # Whatever was published is exactly what the complete run has.
            if os.path.isdir(out):
                names = os.listdir(out)
                published = sum(n.endswith(".tar") for n in names)
                if 0 < published < total_shards:
                    partial += 1
                if any(".tmp-" in n and ".tar" in n for n in names):
                    mid_shard += 1
                for name, digest in tree_hashes(out).items():
                    if ".tmp-" in name:
                        continue
                    self.assertIn(name, self.reference_hashes, f"trial {trials}: stray {name}")
                    self.assertEqual(digest, self.reference_hashes[name],
                                     f"trial {trials}: {name} looks complete but differs")
            # Resume, possibly with another thread count.
            convert(out, threads=rng.choice([1, 2]))
            self.assertEqual(tree_hashes(out), self.reference_hashes, f"trial {trials}")
            shutil.rmtree(out)
        print(f"\nkill/resume: {trials} trials, {killed_mid_run} killed before exit, "
              f"{partial} with some shards published, {mid_shard} mid-shard", file=sys.stderr)
        self.assertGreaterEqual(killed_mid_run, 3, "too few kills landed mid-run")
        self.assertGreaterEqual(partial, 1, "no kill landed between shards")
        self.assertGreaterEqual(mid_shard, 1, "no kill landed inside a shard")

    def test_verify_names_corrupt_shards(self):
        out = self.fresh("corrupt")
        shutil.copytree(self.reference, out)
        self.assertEqual(run_tool("verify", out).returncode, 0)
        truncated, flipped = "synth-000001.tar", "synth-000003.tar"
        path = os.path.join(out, truncated)
        with open(path, "r+b") as f:
            f.truncate(os.path.getsize(path) - 1536)
        path = os.path.join(out, flipped)
        with open(path, "r+b") as f:
            f.seek(2000)
            byte = f.read(1)
            f.seek(2000)
            f.write(bytes([byte[0] ^ 0x01]))
        result = run_tool("verify", out, check=False)
        self.assertEqual(result.returncode, 4, result.stdout + result.stderr)
        bad_lines = [line for line in result.stdout.splitlines() if line.startswith("BAD")]
        self.assertEqual(len(bad_lines), 2, result.stdout)
        self.assertIn(truncated, bad_lines[0])
        self.assertIn(flipped, bad_lines[1])
        report = json.loads(run_tool("verify", out, "--json", check=False).stdout)
        self.assertFalse(report["ok"])
        self.assertEqual(sorted(s["url"] for s in report["shards"] if not s["ok"]),
                         [truncated, flipped])
        # A resume repairs exactly those shards.
        convert(out, threads=2)
        self.assertEqual(tree_hashes(out), self.reference_hashes)

    def test_inspect_json(self):
        report = json.loads(run_tool("inspect", self.reference, "--json").stdout)
        self.assertEqual(report["num_samples"], len(self.dump["samples"]))
        sizes = {f"{s['width']}x{s['height']}" for s in self.dump["samples"].values()}
        self.assertEqual(set(report["image_sizes"]), sizes)
        valid = sum(s["valid_count"] for s in self.dump["samples"].values())
        self.assertEqual(report["valid_pixels"], valid)
        self.assertIn("synth_flow", report["samples"])
        self.assertGreater(report["flow_magnitude_percentiles"]["100"], 0)

    def check_consumer(self, dataset, dump):
        try:
            import torch
            from torch.utils.data import DataLoader
        except ImportError as e:
            self.skipTest(f"python3-torch is not importable ({e}); apt-get install python3-torch")
        loader = DataLoader(dataset, batch_size=None, shuffle=False, num_workers=2)
        seen, workers = set(), set()
        for item in loader:
            key = item["key"]
            expected = dump["samples"][key]
            flow = item["flow"].numpy() if isinstance(item["flow"], torch.Tensor) else item["flow"]
            valid = item["valid"].numpy() if isinstance(item["valid"], torch.Tensor) else item["valid"]
            self.assertEqual(flow.dtype, np.float32, key)
            self.assertEqual(flow.shape, (expected["height"], expected["width"], 2), key)
            self.assertEqual(valid.dtype, np.uint8, key)
            self.assertEqual(valid.shape, (expected["height"], expected["width"]), key)
            self.assertEqual(sha(flow), expected["flow_sha256"], key)
            self.assertEqual(sha(valid), expected["valid_sha256"], key)
            self.assertTrue(np.all(flow[valid == 0] == 0), key)
            self.assertEqual(item["img0_sha256"], expected["img0_sha256"], key)
            self.assertEqual(item["img1_sha256"], expected["img1_sha256"], key)
            img0 = item["img0"].numpy() if isinstance(item["img0"], torch.Tensor) else item["img0"]
            self.assertEqual(img0.shape, (expected["height"], expected["width"], 3), key)
            self.assertEqual(sha(img0), expected["img0_rgb_sha256"], key)
            self.assertEqual(item["meta"], expected["meta"], key)
            seen.add(key)
            workers.add(int(item["worker"]))
        self.assertEqual(seen, set(dump["samples"]))
        self.assertEqual(workers, {0, 1})

    def test_torch_reads_tar_shards(self):
        self.check_consumer(TarShardDataset(self.reference), self.dump)

    def test_torch_reads_kitti16_tar_shards(self):
        out = self.fresh("kitti16")
        dump_path = os.path.join(self.tmp, "dump_kitti16.json")
        convert(out, threads=2, extra=["--flow-codec", "kitti16"], dump=dump_path)
        with open(dump_path) as f:
            dump = json.load(f)
        with tarfile.open(os.path.join(out, "synth-000000.tar"), "r:") as tar:
            exts = [m.name.split(".", 1)[1] for m in tar.getmembers()[:4]]
        self.assertEqual(exts[2:], ["flow.png", "json"])
        self.check_consumer(TarShardDataset(out), dump)

    def test_torch_reads_hdf5_shards(self):
        try:
            import h5py  # noqa: F401
        except ImportError as e:
            self.skipTest(f"python3-h5py is not importable ({e}); apt-get install python3-h5py")
        one, two = self.fresh("hdf5_one"), self.fresh("hdf5_two")
        convert(one, threads=1, extra=["--format", "hdf5"])
        convert(two, threads=2, extra=["--format", "hdf5"])
        self.assertEqual(tree_hashes(one), tree_hashes(two))
        self.assertEqual(run_tool("verify", one).returncode, 0)
        self.check_consumer(Hdf5ShardDataset(one), self.dump)


def main():
    global TOOL
    parser = argparse.ArgumentParser()
    parser.add_argument("--tool", required=True, help="path of shard_pipeline_tool")
    args, rest = e2e_util.parse_arguments(parser, binary=False)
    TOOL = os.path.abspath(args.tool)
    e2e_util.run_tests(rest)


if __name__ == "__main__":
    main()
