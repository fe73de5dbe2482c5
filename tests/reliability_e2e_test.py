#!/usr/bin/env python3
"""Faults lose nothing: bad data, kill -9, disk full (docs/reliability.md).

Drives the real binary on FlyingChairs trees in the native layout
(data/NNNNN_img1.ppm, data/NNNNN_img2.ppm, data/NNNNN_flow.flo and the
authors' FlyingChairs_train_val.txt) written by this test at a small image
size, so that thousands of files take a second to make (`panconvert synth
flyingchairs` renders at the native 512x384, ~0.1 s a pair).

    /usr/bin/python3 tests/reliability_e2e_test.py --panconvert build/tools/panconvert

What it proves:
  * bad data: a seeded random subset of the pairs is damaged (truncated,
    corrupt headers, missing, unreadable, wrong-size image or flow, all-NaN
    flow; as root, the conversions run as uid 65534 so that chmod 000 stops
    reads); the conversion finishes, every damaged pair is in rejects.jsonl with
    a reason naming the damaged file, no good pair is rejected or lost,
    converted + rejected = enumerated = pairs in the tree, and
    `--on-error fail` exits 2 naming the first bad pair's file. Pairs with a
    few NaN vectors are converted with exactly those pixels invalid
    (Middlebury unknowns, the reader's documented rule);
  * crashes: SIGKILL at >= 20 seeded random moments of a conversion, then a
    rerun: every file of the folder is byte-identical (sha256) to an
    uninterrupted run's, every trial; files published before the kill already
    are;
  * disk full: the output folder on a small tmpfs (ENOSPC) and under
    RLIMIT_FSIZE (EFBIG; also the fallback when mounting is not possible):
    exit 3, the error names a path in the output folder and the OS reason,
    no index.json, every published shard byte-identical to the reference, and
    a rerun after freeing space (tmpfs remounted bigger / no limit, same
    folder) completes to byte-identical files.

--large runs the bigger figures of docs/reliability.md (longer than the CI
budget of 90 s).
"""

import argparse
import functools
import hashlib
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import tarfile
import tempfile
import time

import numpy as np

import e2e_util
from e2e_util import flyingchairs_args, run, tree_hashes
from shards_e2e_test import decode_png

LARGE = False
SEED = 12

# Bad-data tree: pairs, image size, damaged pairs per kind.
BAD_PAIRS = 1200
BAD_SIZE = (48, 32)
BAD_PER_KIND = 12
# Kill tree: pairs, image size, samples per shard, trials.
KILL_PAIRS = 120
KILL_SIZE = (96, 72)
KILL_SHARD_SAMPLES = 6
KILL_TRIALS = 20


convert_args = functools.partial(flyingchairs_args, threads=2)


# --- The FlyingChairs native layout ------------------------------------------


def ppm_bytes(image):
    h, w, _ = image.shape
    return b"P6\n%d %d\n255\n" % (w, h) + image.astype(np.uint8).tobytes()


def flo_bytes(flow):
    h, w, _ = flow.shape
    return b"PIEH" + np.array([w, h], "<i4").tobytes() + flow.astype("<f4").tobytes()


def make_pair(rng, size):
    w, h = size
    image1 = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    shift = rng.integers(-3, 4, 2)
    image2 = np.roll(image1, (int(shift[1]), int(shift[0])), axis=(0, 1))
    flow = np.empty((h, w, 2), np.float32)
    flow[..., 0] = shift[0] + rng.normal(0, 0.25, (h, w))
    flow[..., 1] = shift[1] + rng.normal(0, 0.25, (h, w))
    return image1, image2, flow


def write_tree(root, pairs, size, seed):
    """FlyingChairs release layout: every third pair is validation."""
    rng = np.random.default_rng(seed)
    data = os.path.join(root, "data")
    os.makedirs(data)
    for i in range(1, pairs + 1):
        image1, image2, flow = make_pair(rng, size)
        for suffix, payload in (("_img1.ppm", ppm_bytes(image1)),
                                ("_img2.ppm", ppm_bytes(image2)),
                                ("_flow.flo", flo_bytes(flow))):
            with open(os.path.join(data, "%05d%s" % (i, suffix)), "wb") as f:
                f.write(payload)
    with open(os.path.join(root, "FlyingChairs_train_val.txt"), "w") as f:
        f.write("".join("2\n" if i % 3 == 0 else "1\n" for i in range(1, pairs + 1)))


def key_of(number):
    return "flyingchairs_%05d_1_2" % number


NOBODY = 65534


def drop_to_nobody():
    os.setgid(NOBODY)
    os.setuid(NOBODY)


def root_is_exempt_from_permissions(path):
    """True when chmod 000 does not stop this process from reading (root)."""
    try:
        with open(path, "rb") as f:
            f.read(1)
        return True
    except PermissionError:
        return False


def damage_tree(root, rng, per_kind, size):
    """Damages `per_kind` distinct pairs per kind. Returns (damage, notes):
    damage maps pair number -> (kind, damaged file relative to root, expected
    outcome "reject" or "accept"); notes lists kinds not exercised and why
    (chmod 000 as a non-root user whose reads it does not stop)."""
    w, h = size
    data = os.path.join(root, "data")
    numbers = sorted(int(n[:5]) for n in os.listdir(data) if n.endswith("_flow.flo"))
    kinds = ["truncated_flow", "truncated_image", "corrupt_flow_header",
             "corrupt_image_header", "missing_flow", "missing_image",
             "unreadable", "wrong_size_image", "wrong_size_flow", "nan_flow",
             "some_nan_flow"]
    chosen = rng.sample(numbers, per_kind * len(kinds))
    damage, notes = {}, []
    for k, kind in enumerate(kinds):
        for number in chosen[k * per_kind:(k + 1) * per_kind]:
            image = "data/%05d_img%d.ppm" % (number, rng.choice([1, 2]))
            flow = "data/%05d_flow.flo" % number
            target = flow if "flow" in kind else image
            path = os.path.join(root, target)
            size_now = os.path.getsize(path)
            outcome = "reject"
            if kind.startswith("truncated"):
                with open(path, "r+b") as f:
                    f.truncate(rng.randrange(0, size_now))
            elif kind.startswith("corrupt"):
                # Random bytes over the header (magic, dimensions): the pixel
                # payload of PPM and .flo has no checksum, so damage there is
                # undetectable by any reader (docs/reliability.md).
                with open(path, "r+b") as f:
                    f.write(bytes(rng.randrange(256) for _ in range(12)))
            elif kind.startswith("missing"):
                os.remove(path)
            elif kind == "unreadable":
                os.chmod(path, 0)
                # As root the conversions run as NOBODY (see the test).
                if os.geteuid() != 0 and root_is_exempt_from_permissions(path):
                    os.chmod(path, 0o644)
                    if not any("unreadable" in n for n in notes):
                        notes.append("unreadable: not exercised, this test runs as uid "
                                     f"{os.geteuid()} and chmod 000 does not stop its reads")
                    continue
            elif kind == "wrong_size_image":
                bad = np.zeros((h, w - rng.randrange(1, 8), 3), np.uint8)
                with open(path, "wb") as f:
                    f.write(ppm_bytes(bad))
            elif kind == "wrong_size_flow":
                bad = np.zeros((h - rng.randrange(1, 8), w, 2), np.float32)
                with open(path, "wb") as f:
                    f.write(flo_bytes(bad))
            elif kind == "nan_flow":
                with open(path, "wb") as f:
                    f.write(flo_bytes(np.full((h, w, 2), np.nan, np.float32)))
            elif kind == "some_nan_flow":
                with open(path, "rb") as f:
                    flow_values = np.frombuffer(f.read()[12:], "<f4")
                flow_values = flow_values.reshape(h, w, 2).copy()
                flow_values[: h // 4, :, 0] = np.nan
                with open(path, "wb") as f:
                    f.write(flo_bytes(flow_values))
                outcome = "accept"
            damage[number] = (kind, target, outcome)
    return damage, notes


class ReliabilityEndToEnd(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        # The chmod 000 files of the bad-data tree stay removable (as their
        # owner) when the scratch folder is removed.
        super().setUpClass()
        cls.figures = {}

    @classmethod
    def tearDownClass(cls):
        print("\nfigures: " + json.dumps(cls.figures, indent=1, sort_keys=True),
              file=sys.stderr)

    # --- 1. Bad data -----------------------------------------------------------

    def test_bad_data_is_rejected_naming_the_file(self):
        pairs = BAD_PAIRS * (5 if LARGE else 1)
        per_kind = BAD_PER_KIND * (5 if LARGE else 1)
        root = self.fresh("bad_tree")
        start = time.monotonic()
        write_tree(root, pairs, BAD_SIZE, SEED)
        rng = random.Random(SEED)
        damage, notes = damage_tree(root, rng, per_kind, BAD_SIZE)
        files = sum(len(f) for _, _, f in os.walk(root))
        tree_seconds = time.monotonic() - start

        # Root reads chmod 000 files: as root, the conversions run as nobody
        # (the tree is world-readable but for the unreadable files, the
        # output folders world-writable).
        as_nobody = os.geteuid() == 0
        preexec = drop_to_nobody if as_nobody else None
        if as_nobody:
            os.chmod(self.tmp, 0o755)
            notes.append(f"unreadable: root reads chmod 000 files, so the conversions ran as "
                         f"uid {NOBODY} (nobody)")

        def out_dir(name):
            path = self.fresh(name)
            os.makedirs(path)
            os.chmod(path, 0o777)
            return path

        out = out_dir("bad_out")
        start = time.monotonic()
        summary = json.loads(run(*convert_args(root, out), preexec_fn=preexec).stdout)
        convert_seconds = time.monotonic() - start
        expected_rejects = {n for n, (_, _, o) in damage.items() if o == "reject"}

        # Counts: every pair of the tree is enumerated, even one whose flow
        # is missing; converted + rejected = enumerated.
        self.assertEqual(summary["planned_samples"], pairs)
        self.assertEqual(summary["written_samples"] + summary["rejected_samples"], pairs)
        self.assertEqual(summary["rejected_samples"], len(expected_rejects))
        with open(os.path.join(out, "index.json")) as f:
            index = json.load(f)
        self.assertEqual(index["num_planned"], pairs)
        self.assertEqual(index["num_samples"] + index["num_rejects"], pairs)

        # rejects.jsonl: exactly the damaged pairs, each naming its file.
        with open(os.path.join(out, "rejects.jsonl")) as f:
            rejects = [json.loads(line) for line in f]
        by_key = {r["key"]: r for r in rejects}
        self.assertEqual(len(by_key), len(rejects), "a sample rejected twice")
        self.assertEqual(set(by_key), {key_of(n) for n in expected_rejects})
        reasons_by_kind = {}
        for number in expected_rejects:
            kind, target, _ = damage[number]
            reject = by_key[key_of(number)]
            self.assertIn(target, reject["source_paths"], reject)
            self.assertIn(target, reject["reason"],
                          f"{kind}: the reason does not name the damaged file {target}")
            reasons_by_kind.setdefault(kind, reject["reason"])

        # The shards hold every other pair, once, and nothing else.
        stored = []
        nan_valid = {}
        accepted = {key_of(n): n for n, (_, _, o) in damage.items() if o == "accept"}
        for entry in index["shardlist"]:
            with tarfile.open(os.path.join(out, entry["url"])) as tar:
                for member in tar.getmembers():
                    if member.name.endswith(".json"):
                        stored.append(member.name[:-len(".json")])
                    key = member.name.split(".")[0]
                    if key in accepted and member.name.endswith(".valid.png"):
                        nan_valid[key] = decode_png(tar.extractfile(member).read())
        self.assertEqual(len(stored), len(set(stored)))
        self.assertEqual(set(stored),
                         {key_of(n) for n in range(1, pairs + 1)} - {key_of(n) for n in expected_rejects})
        # Pairs with a quarter of NaN u components: those pixels invalid, the rest valid.
        w, h = BAD_SIZE
        for key, valid in nan_valid.items():
            expected = np.full((h, w), 255, np.uint8)
            expected[: h // 4] = 0
            np.testing.assert_array_equal(valid, expected, key)
        self.assertEqual(set(nan_valid), set(accepted))
        run("verify", out)

        # --on-error fail: exit 2 at the first bad pair in plan order.
        failed_out = out_dir("bad_out_fail")
        proc = run(*convert_args(root, failed_out, "--on-error", "fail"), expect=2,
                   preexec_fn=preexec)
        first = rejects[0]
        first_target = damage[int(first["key"].split("_")[1])][1]
        self.assertIn(first_target, proc.stderr, proc.stderr)
        self.assertFalse(os.path.exists(os.path.join(failed_out, "index.json")))
        # It stopped there: only shards before the failing one are published,
        # and they equal the skip run's (same plan, same bytes).
        skip_hashes = tree_hashes(out)
        published = [n for n in os.listdir(failed_out) if n.endswith(".tar")]
        self.assertLess(len(published), len(index["shardlist"]))
        for name in published:
            self.assertEqual(tree_hashes(failed_out)[name], skip_hashes[name], name)

        kinds = {}
        for kind, _, outcome in damage.values():
            kinds.setdefault(kind, {"pairs": 0, "outcome": outcome})["pairs"] += 1
        self.figures["bad_data"] = {
            "pairs": pairs, "files": files, "image_size": BAD_SIZE, "kinds": kinds,
            "notes": notes, "rejected": len(rejects),
            "converted": summary["written_samples"], "tree_seconds": round(tree_seconds, 2),
            "convert_seconds": round(convert_seconds, 2), "example_reasons": reasons_by_kind,
            "fail_mode_stderr": proc.stderr.strip()[-300:]}

    # --- 2. Crashes --------------------------------------------------------------

    @staticmethod
    def timed_reference_run(args, out):
        """Runs the conversion of ARGS into OUT; returns (seconds until its
        first shard file appeared, seconds until it exited)."""
        with tempfile.TemporaryFile() as stderr:  # a pipe could fill up
            start = time.monotonic()
            proc = subprocess.Popen([e2e_util.PANCONVERT, *map(str, args)],
                                    stdout=subprocess.DEVNULL, stderr=stderr)
            first_write = None
            while proc.poll() is None:
                if first_write is None and os.path.isdir(out) and any(
                        ".tar" in n for n in os.listdir(out)):
                    first_write = time.monotonic() - start
                time.sleep(0.001)
            seconds = time.monotonic() - start
            if proc.returncode != 0:
                stderr.seek(0)
                raise AssertionError(f"reference run exited {proc.returncode}: "
                                     f"{stderr.read().decode()}")
        return (seconds if first_write is None else first_write), seconds

    def test_kill_9_and_resume_is_byte_identical(self):
        trials = KILL_TRIALS * (5 if LARGE else 1)
        root = self.fresh("kill_tree")
        write_tree(root, KILL_PAIRS, KILL_SIZE, SEED + 1)
        reference = self.fresh("kill_reference")
        # Kills are drawn from halfway to the first shard file until 90 % of
        # the run: most of a short run is its start (loading the binary,
        # planning), where a kill leaves little to check.
        first_write, reference_seconds = self.timed_reference_run(
            convert_args(root, reference, shard_samples=KILL_SHARD_SAMPLES), reference)
        run_seconds = reference_seconds
        reference_hashes = tree_hashes(reference)
        shards = sum(n.endswith(".tar") for n in reference_hashes)

        rng = random.Random(SEED)
        killed, partial, mid_shard = 0, 0, 0
        start = time.monotonic()
        trial = 0
        # Until `trials` kills have landed before the process exited (a kill
        # after a fast exit under a lighter load is still checked, but does
        # not count, and the kill window shrinks: the reference run may have
        # been slowed by a load that has gone), at most 2x as many runs.
        while killed < trials and trial < trials * 2:
            trial += 1
            out = self.fresh("killed")
            proc = subprocess.Popen(
                [e2e_util.PANCONVERT,
                 *map(str, convert_args(root, out, shard_samples=KILL_SHARD_SAMPLES))],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(min(first_write / 2, 0.9 * run_seconds), 0.9 * run_seconds))
            proc.send_signal(signal.SIGKILL)
            if proc.wait() == -signal.SIGKILL:
                killed += 1
            else:
                run_seconds *= 0.8
            if os.path.isdir(out):
                names = os.listdir(out)
                published = sum(n.endswith(".tar") for n in names)
                partial += 0 < published < shards
                mid_shard += any(n.startswith(".") and ".tar.tmp-" in n for n in names)
                # What was published before the kill is already final.
                for name, digest in tree_hashes(out).items():
                    if ".tmp-" in name:
                        continue
                    self.assertIn(name, reference_hashes, f"trial {trial}: stray {name}")
                    self.assertEqual(digest, reference_hashes[name],
                                     f"trial {trial}: {name} looks complete but differs")
            summary = json.loads(
                run(*convert_args(root, out, shard_samples=KILL_SHARD_SAMPLES)).stdout)
            self.assertEqual(tree_hashes(out), reference_hashes, f"trial {trial}")
            self.assertEqual(summary["shards_kept"] + summary["shards_written"], shards)
        trial_seconds = time.monotonic() - start
        self.assertGreaterEqual(killed, trials, "too few kills landed mid-run")
        self.assertGreaterEqual(partial, 1, "no kill landed between shards")
        self.assertGreaterEqual(mid_shard, 1, "no kill landed inside a shard")
        self.figures["crashes"] = {
            "pairs": KILL_PAIRS, "image_size": KILL_SIZE, "shards": shards, "threads": 2,
            "files": len(reference_hashes), "trials": trial, "killed_mid_run": killed,
            "some_shards_published": partial, "inside_a_shard": mid_shard,
            "identical_after_resume": trial, "uninterrupted_seconds": round(reference_seconds, 2),
            "trials_seconds": round(trial_seconds, 2)}

    # --- 3. Disk full ------------------------------------------------------------

    def check_failed_write(self, proc, out, reference_hashes, os_reason):
        self.assertEqual(proc.returncode, 3, proc.stderr)
        stderr = proc.stderr.strip()
        self.assertIn(os_reason, stderr)
        self.assertIn(out + "/", stderr, "the error does not name a file in the output folder")
        names = os.listdir(out) if os.path.isdir(out) else []
        self.assertNotIn("index.json", names)
        self.assertNotIn("rejects.jsonl", names)
        for name in names:
            if ".tmp-" in name:
                self.fail(f"temporary file {name} left behind")
            if name == ".panconvert.lock":
                continue
            with open(os.path.join(out, name), "rb") as f:
                digest = hashlib.sha256(f.read()).hexdigest()
            self.assertEqual(digest, reference_hashes.get(name),
                             f"{name} looks complete but differs from the reference")
        return sum(n.endswith(".tar") for n in names)

    def test_disk_full_exits_3_and_rerun_completes(self):
        root = self.fresh("full_tree")
        write_tree(root, 24, KILL_SIZE, SEED + 2)
        args = dict(shard_samples=4)
        reference = self.fresh("full_reference")
        run(*convert_args(root, reference, **args))
        reference_hashes = tree_hashes(reference)
        total_bytes = sum(os.path.getsize(os.path.join(reference, n)) for n in reference_hashes)
        figures = {"output_bytes": total_bytes, "files": len(reference_hashes), "runs": []}

        # ENOSPC: tmpfs of a fraction of the output, remounted bigger.
        mount_point = self.fresh("tmpfs")
        os.makedirs(mount_point)
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", mount_point],
                                 capture_output=True, text=True)
        if mounted.returncode == 0:
            try:
                for size_kib in (256, 2048):
                    subprocess.run(["mount", "-o", f"remount,size={size_kib}k", mount_point],
                                   check=True)
                    out = os.path.join(mount_point, f"out_{size_kib}")
                    proc = run(*convert_args(root, out, **args), expect=None)
                    published = self.check_failed_write(proc, out, reference_hashes,
                                                        "No space left on device")
                    subprocess.run(["mount", "-o", "remount,size=64m", mount_point], check=True)
                    run(*convert_args(root, out, **args))
                    self.assertEqual(tree_hashes(out), reference_hashes,
                                     f"tmpfs {size_kib} KiB")
                    figures["runs"].append({"how": f"tmpfs {size_kib} KiB", "exit": 3,
                                            "shards_published_before": published,
                                            "error": proc.stderr.strip()[-300:]})
                    shutil.rmtree(out)
            finally:
                subprocess.run(["umount", mount_point], check=False)
        else:
            figures["tmpfs"] = "not mounted (" + (mounted.stderr.strip() or "no reason") + \
                               "); RLIMIT_FSIZE only"

        # EFBIG: a file-size limit on the process (SIGXFSZ ignored so that
        # write() returns the error), then a rerun without it.
        limit = max(os.path.getsize(os.path.join(reference, n)) for n in reference_hashes) // 2

        def limit_file_size():
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

        out = self.fresh("fsize_out")
        proc = run(*convert_args(root, out, **args), expect=None, preexec_fn=limit_file_size)
        published = self.check_failed_write(proc, out, reference_hashes, "File too large")
        run(*convert_args(root, out, **args))
        self.assertEqual(tree_hashes(out), reference_hashes, "RLIMIT_FSIZE")
        figures["runs"].append({"how": f"RLIMIT_FSIZE {limit} bytes", "exit": 3,
                                "shards_published_before": published,
                                "error": proc.stderr.strip()[-300:]})
        self.figures["disk_full"] = figures


    # --- 4. Files read while planning ------------------------------------------

    def check_planning_damage(self, dataset, damaged, keep_bytes, *args, synth=()):
        """Synth `dataset`, truncate `damaged` (relative to the root) to
        `keep_bytes` and convert: the run completes, the rejects name the file,
        converted + rejected = enumerated; --on-error fail exits 2 naming it;
        no HDF5 diagnostic reaches stderr."""
        root = self.fresh(dataset + "_planning_tree")
        run("synth", dataset, "--out", root, "--seed", 7, *synth)
        path = os.path.join(root, damaged)
        self.assertTrue(os.path.isfile(path), damaged)
        os.truncate(path, keep_bytes)
        out = self.fresh(dataset + "_planning_out")
        proc = run(dataset, "--root", root, "--out", out, "--json", "--progress", "none",
                   *args)
        self.assertNotIn("HDF5-DIAG", proc.stderr)
        summary = json.loads(proc.stdout)
        self.assertGreater(summary["written_samples"], 0)
        self.assertGreater(summary["rejected_samples"], 0)
        with open(os.path.join(out, "index.json")) as f:
            index = json.load(f)
        self.assertEqual(index["num_samples"] + index["num_rejects"], index["num_planned"])
        with open(os.path.join(out, "rejects.jsonl")) as f:
            rejects = [json.loads(line) for line in f]
        naming = [r for r in rejects if damaged in r["reason"]]
        self.assertGreater(len(naming), 0, rejects)
        fail = run(dataset, "--root", root, "--out", self.fresh(dataset + "_planning_fail"),
                   "--on-error", "fail", "--progress", "none", *args, expect=2)
        self.assertIn(damaged, fail.stderr)
        self.assertNotIn("HDF5-DIAG", fail.stderr)
        self.figures.setdefault("planning", {})[dataset] = {
            "damaged": damaged, "written": summary["written_samples"],
            "rejected": summary["rejected_samples"],
            "reason": naming[0]["reason"][:300]}

    def test_truncated_hypersim_depth_drops_one_view(self):
        damaged = "ai_001_001/images/scene_cam_00_geometry_hdf5/frame.0001.depth_meters.hdf5"
        self.check_planning_damage("hypersim", damaged, 3000, synth=("--frames", 4))
        # `pairs` leaves the view out and says so, naming the file.
        pairs = os.path.join(self.tmp, "hypersim_planning_pairs.jsonl")
        proc = run("pairs", "hypersim", "--root",
                   os.path.join(self.tmp, "hypersim_planning_tree"), "--out", pairs)
        self.assertIn("warning: ", proc.stderr)
        self.assertIn(damaged, proc.stderr)
        self.assertNotIn("HDF5-DIAG", proc.stderr)
        with open(pairs) as f:
            lines = [json.loads(line) for line in f if line.strip()]
        self.assertGreater(len(lines), 0)
        self.assertFalse([p for p in lines if 1 in (p["frame0"], p["frame1"])])

    def test_truncated_flyingthings3d_disparity_with_posed_drops_one_view(self):
        self.check_planning_damage("flyingthings3d", "disparity/TRAIN/A/0000/left/0007.pfm",
                                   40, "--tasks", "posed", synth=("--frames", 4))

    def test_truncated_megadepth_depth_prints_no_hdf5_diagnostics(self):
        root = self.fresh("megadepth_probe")
        run("synth", "megadepth", "--out", root, "--seed", 7)
        depths = sorted(
            os.path.relpath(os.path.join(d, f), root)
            for d, _, files in os.walk(root) for f in files if f.endswith(".h5"))
        # The largest: files under 100 KiB are ordinal maps the reader skips.
        largest = max(depths, key=lambda p: os.path.getsize(os.path.join(root, p)))
        size = os.path.getsize(os.path.join(root, largest))
        self.check_planning_damage("megadepth", largest, size // 2)


def main():
    global LARGE
    parser = argparse.ArgumentParser()
    parser.add_argument("--large", action="store_true",
                        help="5x the pairs, damaged pairs and kill trials")
    args, rest = e2e_util.parse_arguments(parser)
    LARGE = args.large
    e2e_util.run_tests(rest)


if __name__ == "__main__":
    main()
