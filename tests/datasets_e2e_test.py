#!/usr/bin/env python3
"""End to end over every dataset reader, through the binary.

For each dataset whose reader has a synthetic generator (`panconvert list
--json`): `panconvert synth` writes the native layout, `panconvert <dataset>`
converts it, `panconvert verify` checks the shards, `panconvert validate`
checks the ground truth by warping (exit 0: no dataset fails), a rerun keeps
every shard, and the CLI's errors have the documented exit codes.

    python3 tests/datasets_e2e_test.py --panconvert build/tools/panconvert \
        [--only NAME ...] [--part K/N]

ctest registers it as three tests, --part 0/3, 1/3 and 2/3 (every third reader
of the sorted list), so that they run side by side.
"""

import argparse
import io
import json
import os
import tarfile

import e2e_util
from e2e_util import run


ONLY = None
PART = (0, 1)  # (k, n): readers k, k + n, k + 2n, ... of the sorted list


def readers():
    doc = json.loads(run("list", "--json").stdout)
    names = sorted(d["name"] for d in doc
                   if d.get("reader", {}).get("synth"))
    if ONLY:
        names = [n for n in names if n in ONLY]
    k, n = PART
    return names[k::n]


class DatasetsEndToEnd(e2e_util.ScratchTestCase):
    def test_every_reader_synth_convert_verify_validate(self):
        names = readers()
        self.assertGreater(len(names), 0, "no reader with a synth generator")
        for name in names:
            with self.subTest(dataset=name):
                root = os.path.join(self.tmp, name)
                out = os.path.join(self.tmp, name + "_shards")
                synth = run("synth", name, "--out", root, "--seed", 3,
                            "--progress", "json")
                # Every generator reports its frames, the last line at the
                # total (docs/cli.md, "Progress and interrupts").
                last = json.loads(synth.stderr.strip().splitlines()[-1])
                self.assertEqual((last["unit"], last["done"]),
                                 ("frames", last["total"]), name)
                summary = json.loads(
                    run(name, "--root", root, "--out", out, "--json",
                        "--shard-samples", 4, "--progress", "none").stdout)
                planned = summary["planned_samples"]
                self.assertGreater(planned, 0, f"{name}: nothing enumerated")
                self.assertEqual(summary["rejected_samples"], 0,
                                 open(os.path.join(out, "rejects.jsonl")).read()
                                 if os.path.exists(
                                     os.path.join(out, "rejects.jsonl"))
                                 else "")
                self.assertEqual(summary["written_samples"], planned)
                # The process's own peak (VmHWM), a few MiB at least and far
                # below this machine's memory for these small trees.
                self.assertGreater(summary["peak_rss_mib"], 4.0)
                self.assertLess(summary["peak_rss_mib"], 4096.0)
                self.check_ppm_members(name, root, out)
                run("verify", out)
                validation = run("validate", out, "--json", expect=None)
                self.assertEqual(
                    validation.returncode, 0,
                    f"{name}: validate exit {validation.returncode}\n"
                    f"{validation.stdout[-4000:]}\n{validation.stderr[-2000:]}")
                # A rerun resumes: every shard verifies and is kept.
                again = json.loads(
                    run(name, "--root", root, "--out", out, "--json",
                        "--shard-samples", 4, "--progress", "none").stdout)
                self.assertEqual(again["shards_written"], 0)
                self.assertEqual(again["shards_kept"], summary["shards"])

    def check_ppm_members(self, name, root, out):
        """KEY.img0.ppm / KEY.img1.ppm hold the bytes of their source files
        (the first two sources of KEY.json): PPM is stored as it is
        (docs/shards.md); FlyingChairs has such members."""
        count = 0
        for url in sorted(f for f in os.listdir(out) if f.endswith(".tar")):
            with tarfile.open(os.path.join(out, url)) as tar:
                members = {m.name: tar.extractfile(m).read()
                           for m in tar.getmembers()}
            for member, data in members.items():
                key, _, ext = member.partition(".")
                if ext not in ("img0.ppm", "img1.ppm"):
                    continue
                sources = json.loads(members[key + ".json"])["sources"]
                source = os.path.join(root, sources[ext == "img1.ppm"])
                with open(source, "rb") as f:
                    self.assertEqual(data, f.read(), f"{member} vs {source}")
                count += 1
        if name == "flyingchairs":
            self.assertGreater(count, 0, "no KEY.img0.ppm member")

    def test_megadepth_scene_info_index(self):
        # --scene-info converts the pairs of one LoFTR index (synth writes
        # one per scene beside the models); a pickle naming any other global
        # than numpy's reconstructors is refused, nothing of it executed.
        if "megadepth" not in readers():
            self.skipTest("megadepth not in this part")
        root = os.path.join(self.tmp, "megadepth_index")
        run("synth", "megadepth", "--out", root, "--seed", 5)
        index = os.path.join(root, "scene_info_0.0_1.0", "0000_0.0_1.0.npz")
        out = os.path.join(self.tmp, "megadepth_index_shards")
        summary = json.loads(
            run("megadepth", "--root", root, "--out", out, "--json",
                "--progress", "none", "--scene-info", index,
                "--min-overlap", 0, "--max-overlap", 1).stdout)
        self.assertGreater(summary["planned_samples"], 0)
        self.assertEqual(summary["written_samples"], summary["planned_samples"])
        run("verify", out)
        evil = os.path.join(self.tmp, "evil_0.1_0.3.npz")
        marker = os.path.join(self.tmp, "executed")
        with open(evil, "wb") as f:
            # pickle.dumps of os.system('touch MARKER'), by hand: GLOBAL
            # posix.system, the argument, REDUCE (protocol 2).
            f.write(b"\x80\x02cposix\nsystem\nX" +
                    len("touch " + marker).to_bytes(4, "little") +
                    ("touch " + marker).encode() + b"\x85R.")
        refused = json.loads(
            run("megadepth", "--root", root, "--out", out + "_evil", "--json",
                "--progress", "none", "--scene-info", evil).stdout)
        self.assertEqual(refused["written_samples"], 0)
        self.assertFalse(os.path.exists(marker))
        with open(os.path.join(out + "_evil", "rejects.jsonl")) as f:
            reason = json.loads(f.readline())["reason"]
        self.assertIn("global posix.system is not accepted", reason)
        self.assertIn("evil_0.1_0.3.npz", reason)

    def test_posed_pairs_file_and_selection_flags(self):
        # `pairs` writes the selection; `--pairs-file` converts exactly it
        # (both directions); the selection flags reach the reader.
        flags = {"hypersim": ["--pairs-per-frame", 1],
                 "megadepth": ["--pairs-per-image", 1]}
        for name in [n for n in readers() if n in flags]:
            with self.subTest(dataset=name):
                root = os.path.join(self.tmp, name + "_pairs")
                run("synth", name, "--out", root, "--seed", 5)
                pairs_path = os.path.join(self.tmp, name + "_pairs.jsonl")
                run("pairs", name, "--root", root, "--out", pairs_path)
                with open(pairs_path) as f:
                    lines = [json.loads(line) for line in f if line.strip()]
                self.assertGreater(len(lines), 1, f"{name}: too few pairs")
                out = os.path.join(self.tmp, name + "_pairs_shards")
                default = json.loads(
                    run(name, "--root", root, "--out", out, "--json",
                        "--progress", "none").stdout)
                self.assertEqual(default["planned_samples"], 2 * len(lines))
                # Only the first pair: exactly its two directions.
                one = os.path.join(self.tmp, name + "_one_pair.jsonl")
                with open(one, "w") as f:
                    f.write(json.dumps(lines[0]) + "\n")
                listed = json.loads(
                    run(name, "--root", root, "--out", out + "_one", "--json",
                        "--pairs-file", one, "--progress", "none").stdout)
                self.assertEqual(listed["planned_samples"], 2)
                fewer = json.loads(
                    run(name, "--root", root, "--out", out + "_fewer",
                        "--json", "--progress", "none",
                        *flags[name]).stdout)
                self.assertLess(fewer["planned_samples"],
                                default["planned_samples"])
                # A malformed pairs file is a data error naming it.
                bad = os.path.join(self.tmp, name + "_bad_pairs.jsonl")
                with open(bad, "w") as f:
                    f.write("{not json\n")
                proc = run(name, "--root", root, "--out", out + "_bad",
                           "--pairs-file", bad, expect=2)
                self.assertIn("_bad_pairs.jsonl", proc.stderr)

    def test_flow_bound_is_relative_to_the_image_size(self):
        # CREStereo layout written here: a 1920x1080 pair whose 1500 px
        # disparity stays valid (bound 3840 px), and a 64x48 pair (bound 128
        # px) with 100 pixels of 200 px per view, invalid and counted.
        if PART[0] != 0:
            self.skipTest("run by part 0")
        try:
            import numpy as np
            from PIL import Image
        except ImportError as e:
            self.skipTest(f"needs numpy and PIL ({e})")
        root = os.path.join(self.tmp, "bound_crestereo")
        tree = os.path.join(root, "tree")
        os.makedirs(tree)
        for name, (w, h), disparity in (("big", (1920, 1080), 1500.0),
                                        ("small", (64, 48), 10.0)):
            for side in ("left", "right"):
                Image.new("RGB", (w, h), (90, 120, 150)).save(
                    os.path.join(tree, f"{name}_{side}.jpg"), quality=90)
                d = np.full((h, w), disparity * 32, np.uint16)
                if name == "small":
                    d[5:15, 20:30] = 200 * 32
                Image.fromarray(d).save(os.path.join(tree, f"{name}_{side}.disp.png"))
        out = os.path.join(self.tmp, "bound_shards")
        summary = json.loads(run("crestereo", "--root", root, "--out", out, "--json",
                                 "--progress", "none").stdout)
        self.assertEqual(summary["written_samples"], 4)
        self.assertEqual(summary["flow_bound_invalidated"], 200)
        text = run("crestereo", "--root", root, "--out", out + "_text",
                   "--progress", "none").stdout
        self.assertIn("200 flow pixels invalid for reaching the flow bound", text)
        with open(os.path.join(out, "index.json")) as f:
            index = json.load(f)
        self.assertEqual(index["flow_bound_invalidated"], 200)
        seen = {}
        for shard in index["shardlist"]:
            with tarfile.open(os.path.join(out, shard["url"])) as tar:
                for member in tar.getmembers():
                    data = tar.extractfile(member).read()
                    key, _, ext = member.name.partition(".")
                    if ext == "json":
                        seen.setdefault(key, {})["meta"] = json.loads(data)
                    elif ext == "valid.png":
                        valid = np.array(Image.open(io.BytesIO(data)))
                        seen.setdefault(key, {})["invalid"] = int((valid == 0).sum())
        self.assertEqual(len(seen), 4)
        for key, sample in seen.items():
            meta = sample["meta"]
            big = meta["size0"] == [1920, 1080]
            self.assertEqual(meta["flow_bound_px"], 3840 if big else 128, key)
            self.assertEqual(meta["flow_bound_invalidated"], 0 if big else 100, key)
            self.assertEqual(sample["invalid"], 0 if big else 100, key)

    def test_kubric_tfds_form(self):
        """`synth kubric --tfds` writes MOVi's TFDS form; the reader finds it
        under the root, converts the samples of the raw form (same keys),
        verify and validate pass; a corrupt record is a data error naming
        shard and record; --tfds is a usage error for other datasets."""
        if "kubric" not in readers():
            self.skipTest("kubric is in another part")
        raw = os.path.join(self.tmp, "kubric_raw")
        tfds = os.path.join(self.tmp, "kubric_tfds")
        run("synth", "kubric", "--out", raw, "--seed", 3, "--sequences", 2)
        run("synth", "kubric", "--out", tfds, "--seed", 3, "--sequences", 2,
            "--tfds")
        data = os.path.join(tfds, "movi_f", "512x512", "1.0.0")
        self.assertTrue(os.path.isfile(os.path.join(data, "features.json")))
        keys = {}
        for name, root in (("raw", raw), ("tfds", tfds)):
            out = os.path.join(self.tmp, "kubric_" + name + "_shards")
            summary = json.loads(run("kubric", "--root", root, "--out", out,
                                     "--json", "--progress", "none").stdout)
            self.assertEqual(summary["rejected_samples"], 0)
            with open(os.path.join(out, "plan.json")) as f:
                plan = json.load(f)
            keys[name] = (plan["keys_sha256"], summary["written_samples"])
            run("verify", out)
            run("validate", out)
        # The same sample keys (plan.json hashes them) and counts.
        self.assertEqual(keys["raw"], keys["tfds"])
        run("synth", "flyingchairs", "--out",
            os.path.join(self.tmp, "chairs_tfds"), "--tfds", expect=1)
        shard = os.path.join(data, "movi_f-train.tfrecord-00000-of-00002")
        with open(shard, "r+b") as f:
            f.seek(os.path.getsize(shard) // 2)
            byte = f.read(1)
            f.seek(os.path.getsize(shard) // 2)
            f.write(bytes([byte[0] ^ 1]))
        proc = run("kubric", "--root", tfds, "--out",
                   os.path.join(self.tmp, "kubric_bad_shards"),
                   "--on-error", "fail", "--progress", "none", expect=2)
        self.assertIn("movi_f-train.tfrecord-00000-of-00002", proc.stderr)
        self.assertIn("record 0", proc.stderr)

    def test_usage_and_data_errors(self):
        if PART[0] != 0:
            self.skipTest("run by part 0")
        names = readers()
        if not names:
            self.skipTest("no reader")
        name = names[0]
        missing = os.path.join(self.tmp, "does_not_exist")
        out = os.path.join(self.tmp, "err_shards")
        # A missing root is a data error naming the path (exit 2).
        proc = run(name, "--root", missing, "--out", out, expect=2)
        self.assertIn("does_not_exist", proc.stderr)
        # Usage errors (exit 1): unknown task, unknown split value.
        run(name, "--root", self.tmp, "--out", out, "--tasks", "depth",
            expect=1)
        run(name, "--root", self.tmp, "--out", out, "--split",
            "no_such_split", expect=1)
        run("synth", "no_such_dataset", "--out", out, expect=1)


def main():
    global ONLY, PART
    parser = argparse.ArgumentParser()
    parser.add_argument("--only", nargs="*", help="dataset names")
    parser.add_argument("--part", default="0/1",
                        help="K/N: every N-th reader from the K-th (ctest "
                             "runs the parts in parallel)")
    args, rest = e2e_util.parse_arguments(parser, synth_from_env=True)
    ONLY = args.only
    try:
        k, n = (int(v) for v in args.part.split("/"))
    except ValueError:
        parser.error(f"--part {args.part}: expected K/N")
    if not 0 <= k < n:
        parser.error(f"--part {args.part}: need 0 <= K < N")
    PART = (k, n)
    e2e_util.run_tests(rest)


if __name__ == "__main__":
    main()
