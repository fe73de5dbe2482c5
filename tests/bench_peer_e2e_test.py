#!/usr/bin/env python3
"""The torchvision peer of `panconvert bench` (tools/bench/peer_torchvision.py,
docs/benchmarks.md) on the bench's quick trees: it writes the members
panconvert writes for the same samples (same names, the same image and flow
bytes for FlyingThings3D and CREStereo, Hypersim's flow from depth + pose
equal where both call it valid), its JSON reports the samples, bytes and
SHA-256 of the tar it wrote, and a module that does not import is a skip
with its reason. With --slow: `panconvert bench --quick --only e2e` with
torchvision and h5py blocked prints one "peer: skipped (...)" line per
reason and still reports every case.

    python3 tests/bench_peer_e2e_test.py --panconvert build/tools/panconvert \\
        --peer tools/bench/peer_torchvision.py [--slow]
"""

import argparse
import glob
import hashlib
import io
import json
import os
import sys
import tarfile
import unittest

import e2e_util
from e2e_util import run, run_process

PEER = None

# The bench's quick cases (tools/bench/pipeline_bench.cc): kind, dataset,
# synth sequences and frames, extra conversion arguments.
CASES = {"flow": ("flyingthings3d", 1, 3, ["--tasks", "flow"]),
         "flow-chairs": ("flyingchairs", 1, 3, []),
         "stereo": ("crestereo", 2, 3, []),
         "posed": ("hypersim", 1, 3, [])}


def importable(*names):
    for name in names:
        try:
            __import__(name)
        except Exception as e:  # noqa: BLE001
            return "%s not importable: %s" % (name, e)
    return None


def tar_members(paths):
    """{member name: bytes} of every tar in PATHS."""
    out = {}
    for path in paths:
        with tarfile.open(path) as tar:
            for m in tar.getmembers():
                out[m.name] = tar.extractfile(m).read()
    return out


def blocking_path(folder):
    """A folder whose torchvision and h5py modules fail to import."""
    os.makedirs(folder, exist_ok=True)
    for name in ("torchvision", "h5py"):
        with open(os.path.join(folder, name + ".py"), "w") as f:
            f.write("raise ImportError('blocked by the test')\n")
    return folder


class PeerTest(e2e_util.ScratchTestCase):

    def convert(self, kind):
        """The quick tree of KIND and panconvert's conversion of it."""
        dataset, sequences, frames, extra = CASES[kind]
        root = os.path.join(self.tmp, kind)
        out = os.path.join(self.tmp, kind + "-out")
        if not os.path.exists(out):
            run("synth", dataset, "--out", root, "--sequences", sequences,
                "--frames", frames)
            run(dataset, "--root", root, "--out", out, "--progress", "none",
                *extra)
        return root, out

    def peer(self, kind, root, converted, samples, env=None):
        """Runs the peer into TMP/KIND-peer/peer.tar; returns its JSON."""
        folder = self.fresh(kind + "-peer")
        os.makedirs(folder)
        argv = [sys.executable, PEER, "--kind", kind, "--root", root,
                "--samples", samples, "--out",
                os.path.join(folder, "peer.tar")]
        if kind == "posed":
            pairs = os.path.join(folder, "pairs.jsonl")
            with open(pairs, "w") as f:
                for name, data in sorted(
                        tar_members(self.shards(converted)).items()):
                    if name.endswith(".json"):
                        f.write(data.decode() + "\n")
            argv += ["--pairs", pairs]
        proc = run_process(*argv, env=env)
        return json.loads(proc.stdout)

    @staticmethod
    def shards(out):
        return sorted(glob.glob(os.path.join(out, "*.tar")))

    def check_peer(self, kind, modules):
        reason = importable(*modules)
        if reason:
            self.skipTest(reason)
        root, out = self.convert(kind)
        ours = tar_members(self.shards(out))
        samples = sum(name.endswith(".json") for name in ours)
        report = self.peer(kind, root, out, samples)
        path = os.path.join(self.tmp, kind + "-peer", "peer.tar")
        with open(path, "rb") as f:
            data = f.read()
        self.assertEqual(report["samples"], samples)
        self.assertEqual(report["bytes"], len(data))
        self.assertEqual(report["sha256"], hashlib.sha256(data).hexdigest())
        self.assertIn(modules[0], report["peer"])
        theirs = tar_members([path])
        self.assertEqual(sorted(theirs), sorted(ours))
        for name in theirs:
            if ".img" in name or (kind != "posed" and
                                  name.endswith(".flow.npy")):
                self.assertEqual(theirs[name], ours[name], name)
            if name.endswith(".json"):
                self.assertEqual(json.loads(theirs[name])["sources"][:2],
                                 json.loads(ours[name])["sources"][:2])
        return theirs, ours

    def test_flow_peer_writes_panconverts_members(self):
        self.check_peer("flow", ["torchvision", "numpy", "PIL"])

    def test_chairs_peer_writes_panconverts_members(self):
        # The PPM members too: both store the source bytes.
        theirs, _ = self.check_peer("flow-chairs",
                                    ["torchvision", "numpy", "PIL"])
        self.assertTrue(any(name.endswith(".img0.ppm") for name in theirs))

    def test_stereo_peer_writes_panconverts_members(self):
        self.check_peer("stereo", ["torchvision", "numpy", "PIL"])

    def test_posed_peer_computes_panconverts_flow(self):
        import numpy as np
        from PIL import Image

        theirs, ours = self.check_peer("posed", ["h5py", "numpy", "PIL"])
        for name in theirs:
            if not name.endswith(".flow.npy"):
                continue
            mask = name.replace(".flow.npy", ".valid.png")
            valid = [np.array(Image.open(io.BytesIO(m[mask]))) > 0
                     for m in (theirs, ours)]
            # The peer's occlusion test samples the nearest pixel, ours
            # interpolates: they disagree on a few edge pixels only.
            self.assertGreater((valid[0] == valid[1]).mean(), 0.99, name)
            both = valid[0] & valid[1]
            flows = [np.load(io.BytesIO(m[name])) for m in (theirs, ours)]
            self.assertLess(np.abs(flows[0] - flows[1])[both].max(), 1e-3)

    def test_a_module_that_does_not_import_is_a_skip(self):
        root, out = self.convert("stereo")
        env = dict(os.environ, PYTHONPATH=blocking_path(
            os.path.join(self.tmp, "blocked")))
        report = self.peer("stereo", root, out, 1, env=env)
        self.assertEqual(report, {
            "skipped": "torchvision not importable: blocked by the test"})
        self.assertFalse(os.path.exists(
            os.path.join(self.tmp, "stereo-peer", "peer.tar")))

    @unittest.skipUnless("--slow" in sys.argv, "runs the bench: --slow")
    def test_bench_goes_on_with_one_line_per_skip(self):
        env = dict(os.environ, PYTHONPATH=blocking_path(
            os.path.join(self.tmp, "blocked")))
        proc = run("bench", "--quick", "--only", "e2e", "--progress", "none",
                   "--python", sys.executable, "--work-dir",
                   os.path.join(self.tmp, "bench"), env=env)
        lines = proc.stdout.splitlines()
        skips = [line.strip() for line in lines if "peer: skipped" in line]
        self.assertEqual(skips, [
            "peer: skipped (h5py not importable: blocked by the test)",
            "peer: skipped (torchvision not importable: blocked by the test)"])
        for dataset in ("flyingthings3d", "flyingchairs", "crestereo", "hypersim"):
            self.assertTrue(any(dataset in line and "x floor" in line
                                for line in lines), dataset)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--peer", required=True,
                        help="tools/bench/peer_torchvision.py")
    parser.add_argument("--slow", action="store_true",
                        help="also run `panconvert bench --quick`")
    args, rest = e2e_util.parse_arguments(parser, synth_from_env=True)
    PEER = os.path.abspath(args.peer)
    e2e_util.run_tests(rest)
