#!/usr/bin/env python3
"""`panconvert infer` end to end, through the binary.

`panconvert synth kitti2015` + `panconvert kitti2015` give stereo and flow
shards; `panconvert infer --matcher onnx` with a network written here that
outputs the constant flow (1.5, -0.5) must report exactly the metrics numpy
computes from the stored GT (flow EPE, Fl-all, 1 px accuracy; disparity EPE
and bad-1 of d = -u); `--out` writes predictions that verify and hold that
constant flow, with the prediction block in every KEY.json; `show` titles
them "predicted flow" and, with `--gt`, adds an end-point-error tile whose
mean is numpy's; `validate` says it checks predicted flow. A TartanAir folder
holding flow, stereo and posed samples checks that SGBM is evaluated on stereo
only (the rest listed as not applicable) and that `--limit N` takes N per
dataset and task; exit 2 when nothing is evaluable; the documented exit codes
hold.

    python3 tests/infer_e2e_test.py --panconvert build/tools/panconvert
"""

import hashlib
import io
import json
import os
import struct
import sys
import tarfile
import zlib

import e2e_util
from e2e_util import run

try:
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper
except ImportError as e:  # pragma: no cover
    print("missing python module:", e)
    sys.exit(77)

CONSTANT_FLOW = (1.5, -0.5)


def decode_gray_png(data):
    """8-bit grayscale, non-interlaced PNG -> (H, W) uint8 (PNG spec 1.2)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, width, height = 8, b"", 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour, _, _, interlace = struct.unpack(
                ">IIBBBBB", body)
            assert depth == 8 and colour == 0 and interlace == 0, "not gray8"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    out = np.zeros((height, width), np.uint8)
    prev = np.zeros(width, np.int32)
    stride = width + 1
    for y in range(height):
        ftype = raw[y * stride]
        line = np.frombuffer(raw, np.uint8, width, y * stride + 1).astype(
            np.int32)
        if ftype == 0:
            cur = line
        elif ftype == 1:  # Sub: a running sum along the row
            cur = np.cumsum(line) & 0xFF
        elif ftype == 2:  # Up
            cur = (line + prev) & 0xFF
        else:  # Average, Paeth: sequential along the row
            cur = np.zeros(width, np.int32)
            for x in range(width):
                a = cur[x - 1] if x > 0 else 0
                b = prev[x]
                if ftype == 3:
                    pred = (a + b) // 2
                else:
                    c = prev[x - 1] if x > 0 else 0
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (
                        b if pb <= pc else c)
                cur[x] = (line[x] + pred) & 0xFF
        out[y] = cur
        prev = cur
    return out


def png_size(path):
    """(width, height) from a PNG's IHDR."""
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", head[16:24])


def read_samples(folder):
    """key -> {"flow": (H, W, 2) float32, "valid": (H, W) bool, "meta"}."""
    with open(os.path.join(folder, "index.json")) as f:
        index = json.load(f)
    samples = {}
    for shard in index["shardlist"]:
        with tarfile.open(os.path.join(folder, shard["url"])) as tar:
            for member in tar.getmembers():
                key, ext = member.name.split(".", 1)
                data = tar.extractfile(member).read()
                entry = samples.setdefault(key, {})
                if ext == "flow.npy":
                    entry["flow"] = np.load(io.BytesIO(data))
                elif ext == "valid.png":
                    entry["valid"] = decode_gray_png(data) == 255
                elif ext == "json":
                    entry["meta"] = json.loads(data)
    return samples


def write_constant_model(path):
    # flow = Conv1x1(Concat(image0, image1)) with zero weights and the
    # constant as bias: (1.5, -0.5) at every pixel.
    def value(name, channels):
        return helper.make_tensor_value_info(name, TensorProto.FLOAT,
                                             [1, channels, "H", "W"])
    w = np.zeros((2, 6, 1, 1), np.float32)
    b = np.array(CONSTANT_FLOW, np.float32)
    nodes = [
        helper.make_node("Concat", ["image0", "image1"], ["both"], axis=1),
        helper.make_node("Conv", ["both", "w", "b"], ["flow"],
                         kernel_shape=[1, 1]),
    ]
    graph = helper.make_graph(nodes, "constant",
                              [value("image0", 3), value("image1", 3)],
                              [value("flow", 2)],
                              [numpy_helper.from_array(w, "w"),
                               numpy_helper.from_array(b, "b")])
    model = helper.make_model(graph,
                              opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 7
    onnx.checker.check_model(model)
    onnx.save(model, path)


class InferEndToEnd(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        root = os.path.join(cls.tmp, "native")
        cls.shards = os.path.join(cls.tmp, "shards")
        run("synth", "kitti2015", "--out", root, "--sequences", "1",
            "--frames", "2")
        run("kitti2015", "--root", root, "--out", cls.shards, "--limit", "3",
            "--threads", "2")
        cls.model = os.path.join(cls.tmp, "constant.onnx")
        write_constant_model(cls.model)
        # One dataset with all three tasks.
        tartan_root = os.path.join(cls.tmp, "tartanair_native")
        cls.mixed = os.path.join(cls.tmp, "mixed")
        run("synth", "tartanair", "--out", tartan_root, "--sequences", "1",
            "--frames", "3")
        run("tartanair", "--root", tartan_root, "--out", cls.mixed,
            "--threads", "2")
        cls.flow_only = os.path.join(cls.tmp, "flow_only")
        run("kitti2015", "--root", root, "--out", cls.flow_only, "--tasks",
            "flow", "--threads", "2")
        cls.pred = os.path.join(cls.tmp, "pred")
        cls.pred_doc = json.loads(run(
            "infer", cls.shards, "--matcher", "onnx", "--model", cls.model,
            "--out", cls.pred, "--json", "--threads", "2").stdout)

    def test_onnx_metrics_equal_numpy_and_predictions_verify(self):
        out = self.pred
        doc = self.pred_doc
        with open(self.model, "rb") as f:
            sha = hashlib.sha256(f.read()).hexdigest()
        self.assertEqual(doc["model_sha256"], sha)
        self.assertEqual(doc["estimates"], ["flow", "stereo", "posed"])
        self.assertEqual(doc["not_applicable"], [])
        self.assertEqual(doc["matcher"], "onnx")
        self.assertEqual(doc["errors"], [])

        gt = read_samples(self.shards)
        constant = np.array(CONSTANT_FLOW, np.float64)
        by_task = {}
        for s in gt.values():
            by_task.setdefault(s["meta"]["task"], []).append(s)
        groups = {(g["dataset"], g["task"]): g for g in doc["groups"]}
        self.assertEqual(set(by_task), {"flow", "stereo"})
        for task, samples in by_task.items():
            g = groups[("kitti2015", task)]
            flows = np.concatenate(
                [s["flow"][s["valid"]].astype(np.float64) for s in samples])
            err = np.linalg.norm(flows - constant, axis=1)
            mag = np.linalg.norm(flows, axis=1)
            self.assertEqual(g["flow"]["pixels"], len(err))
            self.assertAlmostEqual(g["flow"]["epe"], err.mean(), places=5)
            self.assertAlmostEqual(g["flow"]["fl_all"],
                                   np.mean((err > 3) & (err > 0.05 * mag)),
                                   places=9)
            self.assertAlmostEqual(g["flow"]["accuracy_1px"],
                                   np.mean(err < 1), places=9)
            self.assertEqual(g["density"], 1.0)
            if task == "stereo":
                # Left reference: d = -u for both prediction and GT.
                derr = np.abs(-flows[:, 0] - (-constant[0]))
                self.assertAlmostEqual(g["disparity"]["epe"], derr.mean(),
                                       places=5)
                self.assertAlmostEqual(g["disparity"]["bad_1"],
                                       np.mean(derr > 1), places=9)
            else:
                self.assertNotIn("disparity", g)

        run("verify", out)
        predicted = read_samples(out)
        self.assertEqual(set(predicted), set(gt))
        for key, p in predicted.items():
            self.assertTrue(p["valid"].all(), key)
            self.assertTrue((p["flow"] == np.float32(CONSTANT_FLOW)).all(),
                            key)
            self.assertEqual(p["meta"]["prediction"],
                             {"matcher": "onnx", "model_sha256": sha})
            self.assertEqual(p["meta"]["dataset"], gt[key]["meta"]["dataset"])

    def test_classical_predictions_carry_a_null_model_hash(self):
        out = os.path.join(self.tmp, "pred_dis")
        run("infer", self.shards, "--matcher", "dis", "--dis-preset", "0",
            "--out", out, "--threads", "2")
        predicted = read_samples(out)
        self.assertEqual(set(predicted), set(read_samples(self.shards)))
        for key, p in predicted.items():
            self.assertEqual(p["meta"]["prediction"],
                             {"matcher": "dis", "model_sha256": None}, key)

    def test_show_titles_predictions_and_adds_the_epe_tile_with_gt(self):
        gt = read_samples(self.shards)
        key = sorted(k for k, s in gt.items() if s["meta"]["task"] == "flow")[0]
        plain_png = os.path.join(self.tmp, "panel_plain.png")
        epe_png = os.path.join(self.tmp, "panel_epe.png")
        gt_png = os.path.join(self.tmp, "panel_gt.png")
        plain = run("show", self.pred, key, "--out", plain_png).stdout
        with_gt = run("show", self.pred, key, "--gt", self.shards, "--out",
                      epe_png).stdout
        of_gt = run("show", self.shards, key, "--out", gt_png).stdout
        tiles = lambda text: [line for line in text.splitlines()
                              if line.startswith("tiles: ")][0]
        self.assertIn("predicted flow", tiles(plain))
        self.assertNotIn("GT flow", tiles(plain))
        self.assertNotIn("end-point error", tiles(plain))
        self.assertIn("end-point error vs GT", tiles(with_gt))
        self.assertIn("GT flow", tiles(of_gt))
        self.assertNotIn("predicted", tiles(of_gt))
        # The panel grows by one tile row: 480 px wide tiles of the
        # 1242 x 375 frame, a 26 px caption and a 4 px gap.
        w0, h0 = png_size(plain_png)
        w1, h1 = png_size(epe_png)
        self.assertEqual(w1, w0)
        self.assertEqual(h1 - h0, round(480 * 375 / 1242) + 26 + 4)
        # The mean EPE it states is numpy's on the GT-valid pixels.
        flows = gt[key]["flow"][gt[key]["valid"]].astype(np.float64)
        expected = np.linalg.norm(flows - np.array(CONSTANT_FLOW), axis=1)
        line = [l for l in with_gt.splitlines()
                if l.startswith("end-point error vs GT: mean ")][0]
        self.assertAlmostEqual(float(line.split()[5]), expected.mean(),
                               places=3)
        self.assertIn(f"over {len(expected)} of {len(expected)} GT-valid",
                      line)
        # --gt compares a prediction only; a key the GT lacks is exit 2.
        run("show", self.shards, key, "--gt", self.shards, "--out", gt_png,
            expect=1)
        other = os.path.join(self.tmp, "panel_missing.png")
        proc = run("show", self.pred, key, "--gt", self.mixed, "--out", other,
                   expect=2)
        self.assertIn(key, proc.stderr)

    def test_validate_says_it_checks_predicted_flow(self):
        n = len(read_samples(self.pred))
        text = run("validate", self.pred, expect=None).stdout
        self.assertTrue(text.startswith(f"checking predicted flow (matcher "
                                        f"onnx, {n} of {n} samples)"),
                        text[:200])
        doc = json.loads(run("validate", self.pred, "--json",
                             expect=None).stdout)
        self.assertEqual(doc["flow"], "predicted")
        self.assertEqual(doc["prediction_matchers"], ["onnx"])
        gt_doc = json.loads(run("validate", self.shards, "--json").stdout)
        self.assertEqual(gt_doc["flow"], "ground truth")
        self.assertNotIn("predicted",
                         run("validate", self.shards).stdout.splitlines()[0])

    def mixed_counts(self):
        counts = {}
        for s in read_samples(self.mixed).values():
            task = s["meta"]["task"]
            counts[task] = counts.get(task, 0) + 1
        return counts

    def test_sgbm_is_evaluated_on_stereo_only(self):
        counts = self.mixed_counts()
        self.assertEqual(set(counts), {"flow", "stereo", "posed"})
        doc = json.loads(run("infer", self.mixed, "--matcher", "sgbm",
                             "--num-disparities", "64", "--json",
                             "--threads", "2").stdout)
        self.assertEqual(doc["estimates"], ["stereo"])
        self.assertEqual([(g["dataset"], g["task"]) for g in doc["groups"]],
                         [("tartanair", "stereo")])
        self.assertEqual(doc["groups"][0]["samples"], counts["stereo"])
        self.assertIn("disparity", doc["groups"][0])
        self.assertEqual(doc["evaluated"], counts["stereo"])
        self.assertEqual(
            {(n["dataset"], n["task"]): n["samples"]
             for n in doc["not_applicable"]},
            {("tartanair", "flow"): counts["flow"],
             ("tartanair", "posed"): counts["posed"]})
        self.assertEqual({r["task"] for r in doc["per_sample"]}, {"stereo"})
        text = run("infer", self.mixed, "--matcher", "sgbm",
                   "--num-disparities", "64", "--threads", "2").stdout
        self.assertIn("not applicable (sgbm estimates stereo only", text)
        self.assertIn(f"  tartanair / flow: {counts['flow']} samples", text)
        self.assertIn(f"  tartanair / posed: {counts['posed']} samples", text)
        self.assertNotIn("pose: AUC", text)

    def test_limit_takes_n_per_dataset_and_task(self):
        counts = self.mixed_counts()
        # Every task has 2 samples or more, and the first 2 of the folder are
        # not 2 of each (the stereo and posed tasks have more).
        self.assertTrue(all(n >= 2 for n in counts.values()), counts)
        self.assertGreater(counts["stereo"], 2)
        self.assertGreater(counts["posed"], 2)
        doc = json.loads(run("infer", self.mixed, "--matcher", "dis",
                             "--dis-preset", "0", "--limit", "2", "--json",
                             "--threads", "2").stdout)
        self.assertEqual({g["task"]: g["samples"] for g in doc["groups"]},
                         {"flow": 2, "stereo": 2, "posed": 2})
        self.assertEqual(doc["samples"], 6)
        sgbm = json.loads(run("infer", self.mixed, "--matcher", "sgbm",
                              "--num-disparities", "64", "--limit", "2",
                              "--json").stdout)
        self.assertEqual([g["samples"] for g in sgbm["groups"]], [2])
        self.assertEqual([n["samples"] for n in sgbm["not_applicable"]],
                         [2, 2])

    def test_exit_2_when_nothing_is_evaluable(self):
        proc = run("infer", self.flow_only, "--matcher", "sgbm",
                   "--num-disparities", "64", expect=2)
        self.assertIn("nothing evaluated", proc.stderr)
        self.assertIn("not applicable", proc.stderr)
        self.assertIn(f"kitti2015 / flow {len(read_samples(self.flow_only))}",
                      proc.stderr)
        # The report still lists what was skipped.
        self.assertIn("not applicable", proc.stdout)
        # An ONNX model declared for stereo only, the same.
        run("infer", self.flow_only, "--matcher", "onnx", "--model",
            self.model, "--model-tasks", "stereo", expect=2)
        doc = json.loads(run("infer", self.flow_only, "--matcher", "onnx",
                             "--model", self.model, "--model-tasks",
                             "flow", "--json").stdout)
        self.assertEqual(doc["estimates"], ["flow"])
        self.assertEqual(doc["evaluated"], len(read_samples(self.flow_only)))

    def test_dis_and_sgbm_run(self):
        for matcher in ("dis", "sgbm"):
            with self.subTest(matcher=matcher):
                doc = json.loads(run("infer", self.shards, "--matcher",
                                     matcher, "--json", "--limit", "1",
                                     "--num-disparities", "64").stdout)
                self.assertEqual(doc["matcher"], matcher)
                # One flow and one stereo sample; SGBM takes the stereo one.
                self.assertEqual(doc["samples"], 2 if matcher == "dis" else 1)
                self.assertIsNone(doc["model_sha256"])
                self.assertGreater(doc["groups"][0]["flow"]["pixels"], 0)
        text = run("infer", self.shards, "--matcher", "dis").stdout
        self.assertIn("flow: EPE", text)

    def test_exit_codes(self):
        run("infer", self.shards, expect=1)  # --matcher missing
        run("infer", self.shards, "--matcher", "raft", expect=1)
        run("infer", self.shards, "--matcher", "onnx", expect=1)  # no model
        run("infer", self.shards, "--matcher", "dis", "--model", self.model,
            expect=1)
        garbage = os.path.join(self.tmp, "garbage.onnx")
        with open(garbage, "wb") as f:
            f.write(b"not a model")
        run("infer", self.shards, "--matcher", "onnx", "--model", garbage,
            expect=1)
        run("infer", self.shards, "--matcher", "onnx", "--model",
            os.path.join(self.tmp, "missing.onnx"), expect=2)
        run("infer", os.path.join(self.tmp, "missing"), "--matcher", "dis",
            expect=2)
        run("infer", self.shards, "--matcher", "dis", "--model-tasks",
            "flow", expect=1)
        run("infer", self.shards, "--matcher", "onnx", "--model", self.model,
            "--model-tasks", "depth", expect=1)


if __name__ == "__main__":
    e2e_util.main(synth_from_env=True)
