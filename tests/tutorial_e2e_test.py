#!/usr/bin/env python3
"""docs/tutorial_training.md works as written, through the installed binary.

Installs the build into a temporary prefix (`cmake --install`), puts
PREFIX/bin on PATH and PREFIX/share/panconvert on PYTHONPATH as the tutorial
says, synthesises FlyingChairs, FlyingThings3D (frames re-saved as RGBA PNG, as
the real dataset ships them) and CREStereo (left images re-saved as grey
JPEG), builds one corpus with the npy flow codec and one with kitti16, then
runs the tutorial's Python snippet as written (only the corpus path and the
step count changed) with OpenCV blocked, so that the loader decodes with
Pillow, and checks every sample it yields against the shard members decoded
here. Also: a missing or undecodable member raises an error naming the shard
and member.

    python3 tests/tutorial_e2e_test.py --build-dir build --source . [--cmake cmake]
"""

import argparse
import glob
import importlib
import importlib.util
import io
import json
import os
import re
import sys
import tarfile
import unittest

import numpy as np

import e2e_util
from e2e_util import run_process


ARGS = None
SNIPPET_STEPS = 24


def tutorial_snippet(corpus):
    """The tutorial's ```python block, pointed at `corpus` and made finite."""
    with open(os.path.join(ARGS.source, "docs", "tutorial_training.md")) as f:
        blocks = re.findall(r"```python\n(.*?)```", f.read(), re.S)
    assert len(blocks) == 1, f"expected one python block, found {len(blocks)}"
    code = blocks[0]
    for old, new in (('"/corpus"', repr(corpus)),
                     ("steps = 100_000", f"steps = {SNIPPET_STEPS}")):
        assert code.count(old) == 1, f"the tutorial's snippet no longer has {old}"
        code = code.replace(old, new)
    return code


def child_main(snippet_path, out_path):
    """Runs the snippet with cv2 unimportable and records every sample the
    DataLoader hands to the loop (type, dtype, shape and values)."""
    sys.modules["cv2"] = None  # `import cv2` raises ImportError
    import torch
    import torch.utils.data

    seen = []

    class RecordingLoader(torch.utils.data.DataLoader):
        def __iter__(self):
            for sample in super().__iter__():
                seen.append(sample)
                yield sample

    torch.utils.data.DataLoader = RecordingLoader
    with open(snippet_path) as f:
        code = f.read()
    namespace = {"__name__": "__tutorial__"}
    exec(compile(code, "tutorial_training.md", "exec"), namespace)
    import corpus_loader
    assert corpus_loader.cv2 is None, "cv2 was importable"
    arrays, records = {}, []
    for i, sample in enumerate(seen):
        record = {"key": sample["key"], "meta": sample["meta"], "tensors": {}}
        for name in ("img0", "img1", "flow", "valid"):
            value = sample[name]
            record["tensors"][name] = [type(value).__name__, str(value.dtype),
                                       list(value.shape)]
            arrays[f"{i}_{name}"] = value.numpy()
        records.append(record)
    np.savez(out_path, **arrays)
    with open(out_path + ".json", "w") as f:
        json.dump({"records": records, "loader_file": corpus_loader.__file__,
                   "task": namespace["task"]}, f)


def shard_members(corpus):
    """key -> (shard path, {field: bytes}) over every shard of the corpus."""
    with open(os.path.join(corpus, "corpus.json")) as f:
        doc = json.load(f)
    out = {}
    for dataset in doc["datasets"]:
        for shard in dataset["shardlist"]:
            path = os.path.join(corpus, shard["url"])
            with tarfile.open(path) as tar:
                for member in tar:
                    key, _, field = member.name.partition(".")
                    out.setdefault(key, (path, {}))[1][field] = tar.extractfile(member).read()
    return out


def member(members, prefix):
    return next(v for k, v in members.items() if k.startswith(prefix + "."))


def pil_rgb(data):
    from PIL import Image
    with Image.open(io.BytesIO(data)) as image:
        return np.asarray(image.convert("RGB")), image.mode


class TutorialEndToEnd(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        for module in ("torch", "PIL"):
            if importlib.util.find_spec(module) is None:
                raise unittest.SkipTest(f"{module} is not installed (python3-torch, python3-pil)")
        super().setUpClass()
        cls.prefix = os.path.join(cls.tmp, "prefix")
        run_process(ARGS.cmake, "--install", ARGS.build_dir, "--prefix", cls.prefix)
        cls.env = dict(os.environ,
                       PATH=os.path.join(cls.prefix, "bin") + os.pathsep + os.environ["PATH"],
                       PYTHONPATH=os.path.join(cls.prefix, "share", "panconvert"),
                       PANCONVERT_DATA=os.path.join(cls.tmp, "data"))
        data = cls.env["PANCONVERT_DATA"]
        for name, frames in (("flyingchairs", 3), ("flyingthings3d", 2), ("crestereo", 3)):
            run_process("panconvert", "synth", name, "--out", os.path.join(data, name),
                        "--seed", 4, "--frames", frames, env=cls.env)
        cls.resave_images(data)
        recipe = {"recipe_version": 1, "name": "tutorial", "shard_samples": 8,
                  "stages": ["stage2"],
                  "datasets": [{"name": n, "root": "${PANCONVERT_DATA}/" + n,
                                "weight": w, "stages": ["stage2"]}
                               for n, w in (("flyingchairs", 8.0), ("flyingthings3d", 1.0),
                                            ("crestereo", 4.0))]}
        cls.corpora = {}
        for codec in ("npy", "kitti16"):
            path = os.path.join(cls.tmp, f"recipe_{codec}.json")
            with open(path, "w") as f:
                json.dump(dict(recipe, flow_codec=codec), f)
            corpus = os.path.join(cls.tmp, f"corpus_{codec}")
            run_process("panconvert", "build", path, "--out", corpus, "--progress", "none",
                        "--threads", 2, env=cls.env)
            cls.corpora[codec] = corpus

    @staticmethod
    def resave_images(data):
        """FlyingThings3D frames as RGBA PNG (as shipped), CREStereo's left
        images as grey JPEG: the loader must make RGB of both."""
        from PIL import Image
        for path in glob.glob(os.path.join(data, "flyingthings3d", "frames_*", "**", "*.png"),
                              recursive=True):
            with Image.open(path) as image:
                rgba = image.convert("RGBA")
            rgba.save(path)
        for path in glob.glob(os.path.join(data, "crestereo", "**", "*_left.jpg"),
                              recursive=True):
            with Image.open(path) as image:
                grey = image.convert("L")
            grey.save(path, quality=95)

    def run_snippet(self, codec):
        snippet = os.path.join(self.tmp, f"snippet_{codec}.py")
        with open(snippet, "w") as f:
            f.write(tutorial_snippet(self.corpora[codec]))
        out = os.path.join(self.tmp, f"seen_{codec}.npz")
        proc = run_process(sys.executable, os.path.abspath(__file__), "--child", snippet,
                           out, env=self.env)
        self.assertNotIn("not writable", proc.stderr)  # torch on read-only arrays
        with open(out + ".json") as f:
            result = json.load(f)
        self.assertEqual(os.path.dirname(result["loader_file"]),
                         os.path.join(self.prefix, "share", "panconvert"))
        self.assertEqual(len(result["records"]), SNIPPET_STEPS)
        return result["records"], np.load(out)

    def check_images_and_meta(self, records, arrays, members_of):
        modes = set()
        for i, record in enumerate(records):
            shard, members = members_of[record["key"]]
            h, w = arrays[f"{i}_flow"].shape[:2]
            self.assertEqual(record["tensors"]["img0"], ["Tensor", "torch.uint8", [h, w, 3]])
            self.assertEqual(record["tensors"]["flow"], ["Tensor", "torch.float32", [h, w, 2]])
            self.assertEqual(record["tensors"]["valid"], ["Tensor", "torch.bool", [h, w]])
            self.assertEqual(record["meta"], json.loads(members["json"]))
            for name in ("img0", "img1"):
                expected, mode = pil_rgb(member(members, name))
                modes.add(mode)
                np.testing.assert_array_equal(arrays[f"{i}_{name}"], expected,
                                              f"{shard} {record['key']}.{name}")
        # The RGBA and grey sources were among the samples drawn.
        self.assertTrue({"RGB", "RGBA", "L"} <= modes, modes)
        datasets = {r["meta"]["dataset"] for r in records}
        self.assertEqual(datasets, {"flyingchairs", "flyingthings3d", "crestereo"})

    def test_installed_binary_runs(self):
        binary = os.path.join(self.prefix, "bin", "panconvert")
        self.assertRegex(run_process(binary, "--version").stdout, r"panconvert \d+\.\d+")
        self.assertIn("flyingchairs", run_process(binary, "list").stdout)
        with open(os.path.join(ARGS.source, "examples", "corpus_loader.py"), "rb") as f:
            source = f.read()
        with open(os.path.join(self.prefix, "share", "panconvert", "corpus_loader.py"), "rb") as f:
            self.assertEqual(f.read(), source)
        self.assertTrue(os.path.isfile(
            os.path.join(self.prefix, "share", "panconvert", "manifests", "panmatch.json")))

    def test_snippet_npy_codec_without_opencv(self):
        records, arrays = self.run_snippet("npy")
        members_of = shard_members(self.corpora["npy"])
        self.check_images_and_meta(records, arrays, members_of)
        for i, record in enumerate(records):
            members = members_of[record["key"]][1]
            np.testing.assert_array_equal(arrays[f"{i}_flow"],
                                          np.load(io.BytesIO(members["flow.npy"])))
            from PIL import Image
            valid = np.asarray(Image.open(io.BytesIO(members["valid.png"]))) > 0
            np.testing.assert_array_equal(arrays[f"{i}_valid"], valid)

    def test_snippet_kitti16_codec_without_opencv(self):
        records, arrays = self.run_snippet("kitti16")
        members_of = shard_members(self.corpora["kitti16"])
        self.check_images_and_meta(records, arrays, members_of)
        # The npy corpus holds the same samples at float32: kitti16 is 1/64 px
        # (error <= 1/128 px) with the same validity where |u|, |v| <= 511.
        exact = shard_members(self.corpora["npy"])
        for i, record in enumerate(records):
            self.assertIn("flow.png", members_of[record["key"]][1])
            members = exact[record["key"]][1]
            flow = np.load(io.BytesIO(members["flow.npy"]))
            from PIL import Image
            valid = np.asarray(Image.open(io.BytesIO(members["valid.png"]))) > 0
            valid &= (np.abs(flow) <= 511).all(axis=2)
            np.testing.assert_array_equal(arrays[f"{i}_valid"], valid, record["key"])
            error = np.abs(arrays[f"{i}_flow"] - np.where(valid[..., None], flow, 0))
            self.assertLessEqual(error.max(), 1 / 128 + 1e-4, record["key"])

    def loader(self):
        sys.modules["cv2"] = None
        sys.path.insert(0, os.path.join(self.prefix, "share", "panconvert"))
        try:
            return importlib.import_module("corpus_loader")
        finally:
            sys.path.pop(0)

    def test_png16_decoders_agree(self):
        loader = self.loader()
        members = next(m for _, m in shard_members(self.corpora["kitti16"]).values()
                       if m["json"] and json.loads(m["json"])["dataset"] == "flyingchairs")
        data = members["flow.png"]
        exact = loader.decode_png16(data)
        self.assertEqual(exact.dtype, np.uint16)
        np.testing.assert_array_equal(loader._decode_png16_rgb_pillow(data), exact)
        self.assertTrue((exact[:, :, 2] <= 1).all())

    def test_missing_or_undecodable_member_names_shard_and_member(self):
        loader = self.loader()
        shard, members = next(iter(shard_members(self.corpora["npy"]).values()))
        sample = next(s for s in loader.read_shard(shard))
        self.assertEqual(set(sample["members"]), set(members))
        image_field = next(f for f in members if f.startswith("img1."))
        for field, change in (("valid.png", None), (image_field, b"\x89PNG broken"),
                              ("flow.npy", b"not npy")):
            broken = dict(sample, members=dict(sample["members"]))
            if change is None:
                del broken["members"][field]
            else:
                broken["members"][field] = change
            with self.assertRaises(loader.ShardMemberError) as caught:
                loader.decode(broken)
            message = str(caught.exception)
            self.assertIn(shard, message)
            self.assertIn(f"{sample['key']}.{field}", message)


def main():
    global ARGS
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        child_main(sys.argv[2], sys.argv[3])
        return
    parser = argparse.ArgumentParser()
    parser.add_argument("--build-dir", required=True)
    parser.add_argument("--source", required=True)
    parser.add_argument("--cmake", default="cmake")
    ARGS, rest = e2e_util.parse_arguments(parser, binary=False)
    ARGS.build_dir = os.path.abspath(ARGS.build_dir)
    ARGS.source = os.path.abspath(ARGS.source)
    e2e_util.run_tests(rest)


if __name__ == "__main__":
    main()
