#!/usr/bin/env python3
"""Output folders are never clobbered; resume never keeps stale results (docs/cli.md,
"Output folders" and "Interrupts"; docs/shards.md, "Identity").

Drives the real binary on FlyingChairs trees in the native layout written by
tests/reliability_e2e_test.py's helpers (small images, so thousands of pairs take a
second to make), synthetic MegaDepth / AutoFlow trees, and a one-dataset recipe.

    /usr/bin/python3 tests/output_folder_e2e_test.py --panconvert build/tools/panconvert

What it proves:
  * a second dataset (or another flow codec) into the same --out exits 1 naming what the
    folder holds and what was asked, changing nothing; --force replaces it;
  * a user's file named like a shard is never deleted: in the way it is exit 1 naming it
    (also with --force), out of the way it is left alone;
  * two runs at once: the second exits 3 at once with "DIR is being written by another
    panconvert (pid N, since T)", N the first run's pid; the same for build;
  * SIGINT / SIGTERM mid-run: exit 130 / 143, "interrupted: N of M shards complete; run
    the same command again to resume", no temporary file left, and the rerun gives files
    byte-identical to an uninterrupted run; the same for build;
  * concurrent workers of a split build share the corpus folder (same index twice:
    exit 3) and give the single-process bytes; infer --out refuses a folder of another
    conversion and never replaces a file it did not write;
  * synth --out refuses a non-empty folder that is not its own output of the same
    dataset, and with --force never replaces a file it did not write;
  * identity: a change of root rule (--follow-symlinks), split, limit, pair options, a
    pairs file's content re-plans and keeps no shard converted under the old options.
"""

import functools
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import time

import e2e_util
from e2e_util import flyingchairs_args, run, tree_hashes
from reliability_e2e_test import write_tree

# A tree of 24 shards: a run stopped after its first shard is still mid-way.
SLOW_PAIRS = 1200
SLOW_SIZE = (160, 120)

chairs = functools.partial(flyingchairs_args, threads=1)


def wait_for(predicate, proc, seconds=60):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.01)
    return False


def pause_after_first_record(proc, folder):
    """Stops PROC (SIGSTOP) once FOLDER holds a shard record: the run stays
    mid-way, holding its lock, however fast it converts and however loaded the
    machine is. Returns False when it ended before its first record."""
    if not wait_for(lambda: records_in(folder), proc):
        return False
    proc.send_signal(signal.SIGSTOP)
    return True


def interrupt_paused(proc, sig):
    """Sends SIG to the stopped PROC, then resumes it: the signal is pending
    when it continues, so it lands before the run can finish."""
    proc.send_signal(sig)
    proc.send_signal(signal.SIGCONT)
    return proc.communicate(timeout=60)


def write_recipe(folder, name, root, samples):
    """A one-dataset recipe over a FlyingChairs tree."""
    path = os.path.join(folder, name + ".json")
    with open(path, "w") as f:
        json.dump({"recipe_version": 1, "name": name, "seed": 0, "shard_samples": 50,
                   "flow_codec": "npy", "stages": ["s"],
                   "datasets": [{"name": "flyingchairs", "root": root, "tasks": ["flow"],
                                 "target_samples": samples, "weight": 1.0,
                                 "stages": ["s"]}]}, f)
    return path


def records_in(folder):
    try:
        return [n for n in os.listdir(folder) if n.endswith(".record.json")]
    except FileNotFoundError:
        return []


class OutputFolderEndToEnd(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.small = os.path.join(cls.tmp, "small_tree")
        write_tree(cls.small, 30, (48, 32), 1)
        cls.slow = os.path.join(cls.tmp, "slow_tree")
        write_tree(cls.slow, SLOW_PAIRS, SLOW_SIZE, 2)
        cls.slow_reference = os.path.join(cls.tmp, "slow_reference")
        run(*chairs(cls.slow, cls.slow_reference, threads=2))
        cls.slow_recipe = write_recipe(cls.tmp, "slow", cls.slow, SLOW_PAIRS)
        cls.build_reference = os.path.join(cls.tmp, "build_reference")
        run("build", cls.slow_recipe, "--out", cls.build_reference, "--threads", 2,
            "--progress", "none")

    # --- ownership -------------------------------------------------------------

    def test_another_dataset_or_codec_is_refused_naming_both(self):
        out = self.fresh("two_datasets")
        run(*chairs(self.small, out))
        before = tree_hashes(out)
        autoflow = self.fresh("autoflow_tree")
        run("synth", "autoflow", "--out", autoflow)
        proc = run("autoflow", "--root", autoflow, "--out", out, "--progress", "none",
                   expect=1)
        self.assertIn(f"{out} holds the output of another conversion", proc.stderr)
        self.assertIn('datasets ["flyingchairs"] (asked: ["autoflow"])', proc.stderr)
        self.assertIn("prefix flyingchairs (asked: autoflow)", proc.stderr)
        self.assertIn("--force", proc.stderr)
        self.assertEqual(tree_hashes(out), before)
        proc = run(*chairs(self.small, out, "--flow-codec", "kitti16"), expect=1)
        self.assertIn("flow_codec npy (asked: kitti16)", proc.stderr)
        self.assertEqual(tree_hashes(out), before)
        # --force replaces what the folder's records list, and only that.
        with open(os.path.join(out, "notes.txt"), "w") as f:
            f.write("mine")
        run("autoflow", "--root", autoflow, "--out", out, "--progress", "none", "--force")
        names = os.listdir(out)
        self.assertFalse([n for n in names if n.startswith("flyingchairs-")], names)
        self.assertIn("autoflow-000000.tar", names)
        self.assertIn("notes.txt", names)
        run("verify", out)

    def test_a_file_it_did_not_write_is_never_deleted(self):
        out = self.fresh("foreign")
        os.makedirs(out)
        mine = os.path.join(out, "flyingchairs-000001.tar")
        with open(mine, "wb") as f:
            f.write(b"my own tar")
        for extra in ((), ("--force",)):
            proc = run(*chairs(self.small, out, *extra, shard_samples=5), expect=1)
            self.assertIn(f"{mine} is in the way: panconvert did not write it", proc.stderr)
            with open(mine, "rb") as f:
                self.assertEqual(f.read(), b"my own tar")
            self.assertNotIn("plan.json", os.listdir(out))
        # Out of the way (the plan has 2 shards), it stays through conversions and
        # resumes.
        os.rename(mine, os.path.join(out, "flyingchairs-000009.tar"))
        run(*chairs(self.small, out))
        run(*chairs(self.small, out, "--limit", 10))
        with open(os.path.join(out, "flyingchairs-000009.tar"), "rb") as f:
            self.assertEqual(f.read(), b"my own tar")
        # A plan.json panconvert did not write is refused too.
        other = self.fresh("foreign_plan")
        os.makedirs(other)
        with open(os.path.join(other, "plan.json"), "w") as f:
            f.write("my plan")
        proc = run(*chairs(self.small, other), expect=1)
        self.assertIn(os.path.join(other, "plan.json") + " is in the way", proc.stderr)

    # --- lock and interrupts -----------------------------------------------------

    def test_second_run_exits_3_and_interrupt_resumes_identically(self):
        reference = tree_hashes(self.slow_reference)
        shards = sum(n.endswith(".tar") for n in reference)
        for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
            out = self.fresh(f"interrupted_{code}")
            first = subprocess.Popen([e2e_util.PANCONVERT, *map(str, chairs(self.slow, out))],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
            self.assertTrue(pause_after_first_record(first, out),
                            "the conversion ended before its first shard")
            second = run(*chairs(self.slow, out), expect=3)
            self.assertRegex(
                second.stderr,
                re.escape(f"{out} is being written by another panconvert (pid {first.pid}, "
                          "since ") + r"\d{4}-\d\d-\d\dT")
            _, stderr = interrupt_paused(first, sig)
            self.assertEqual(first.returncode, code, stderr)
            match = re.search(r"interrupted: (\d+) of (\d+) shards complete; run the same "
                              r"command again to resume", stderr)
            self.assertTrue(match, stderr)
            self.assertEqual(int(match.group(2)), shards)
            complete = int(match.group(1))
            self.assertLess(complete, shards, "the signal landed after the last shard")
            names = os.listdir(out)
            self.assertFalse([n for n in names if ".tmp-" in n], names)
            self.assertEqual(len(records_in(out)), complete)
            self.assertNotIn("index.json", names)
            summary = json.loads(run(*chairs(self.slow, out)).stdout)
            self.assertEqual(summary["shards_kept"], complete)
            self.assertEqual(tree_hashes(out), reference, sig)

    def test_build_lock_interrupt_and_recipe_ownership(self):
        recipe, reference = self.slow_recipe, self.build_reference
        out = self.fresh("build_interrupted")
        first = subprocess.Popen(
            [e2e_util.PANCONVERT, "build", recipe, "--out", out, "--threads", "1", "--progress",
             "none"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.assertTrue(pause_after_first_record(first, os.path.join(out, "flyingchairs")))
        second = run("build", recipe, "--out", out, "--progress", "none", expect=3)
        self.assertIn(f"{out} is being written by another panconvert (pid {first.pid}",
                      second.stderr)
        worker = run("build", recipe, "--out", out, "--worker-index", 0, "--num-workers", 2,
                     "--progress", "none", expect=3)
        self.assertIn("is being written by another panconvert", worker.stderr)
        _, stderr = interrupt_paused(first, signal.SIGINT)
        self.assertEqual(first.returncode, 130, stderr)
        self.assertRegex(stderr, r"interrupted: \d+ of \d+ shards complete; run the same "
                                 r"command again to resume")
        self.assertNotIn("corpus.json", os.listdir(out))
        run("build", recipe, "--out", out, "--threads", 1, "--progress", "none")
        self.assertEqual(tree_hashes(out), tree_hashes(reference))
        # Another recipe into the same corpus folder: refused naming both.
        other = write_recipe(self.tmp, "other", self.slow, 10)
        proc = run("build", other, "--out", out, "--progress", "none", expect=1)
        self.assertIn("holds the corpus of recipe 'slow' (asked: 'other')", proc.stderr)
        self.assertEqual(tree_hashes(out), tree_hashes(reference))

    def test_concurrent_workers_share_the_corpus(self):
        recipe, reference = self.slow_recipe, self.build_reference
        out = self.fresh("workers_out")
        workers = [subprocess.Popen(
            [e2e_util.PANCONVERT, "build", recipe, "--out", out, "--threads", "1", "--progress",
             "none", "--worker-index", str(i), "--num-workers", "2"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in (0, 1)]
        self.assertTrue(wait_for(lambda: records_in(os.path.join(out, "flyingchairs")),
                                 workers[0]))
        # The same worker index twice is refused; the two workers run side by side.
        twin = run("build", recipe, "--out", out, "--worker-index", 1, "--num-workers", 2,
                   "--progress", "none", expect=None)
        for worker in workers:
            _, stderr = worker.communicate(timeout=120)
            self.assertEqual(worker.returncode, 0, stderr)
        if twin.returncode != 0:  # it may also have started after worker 1 ended
            self.assertEqual(twin.returncode, 3, twin.stderr)
            self.assertIn("(worker 1 of a split build)", twin.stderr)
        run("build", recipe, "--out", out, "--index", "--progress", "none")
        self.assertEqual(tree_hashes(out), tree_hashes(reference))

    def test_infer_out_never_replaces_what_it_did_not_write(self):
        shards = self.fresh("infer_shards")
        run(*chairs(self.small, shards, "--limit", 4))
        proc = run("infer", shards, "--matcher", "dis", "--out", shards, expect=1)
        self.assertIn("prefix flyingchairs (asked: pred)", proc.stderr)
        run("verify", shards)
        out = self.fresh("infer_out")
        os.makedirs(out)
        mine = os.path.join(out, "pred-000000.tar")
        with open(mine, "wb") as f:
            f.write(b"mine")
        proc = run("infer", shards, "--matcher", "dis", "--out", out, expect=1)
        self.assertIn(f"{mine} is in the way", proc.stderr)
        with open(mine, "rb") as f:
            self.assertEqual(f.read(), b"mine")
        os.remove(mine)
        run("infer", shards, "--matcher", "dis", "--out", out)
        run("infer", shards, "--matcher", "dis", "--out", out)  # its own: rewritten
        run("verify", out)
        # Predictions of other shards (another dataset) replace these only with
        # --force.
        autoflow = self.fresh("infer_autoflow_tree")
        run("synth", "autoflow", "--out", autoflow)
        other = self.fresh("infer_autoflow_shards")
        run("autoflow", "--root", autoflow, "--out", other, "--progress", "none")
        proc = run("infer", other, "--matcher", "dis", "--out", out, expect=1)
        self.assertIn('datasets ["flyingchairs"] (asked: ["autoflow"])', proc.stderr)
        run("infer", other, "--matcher", "dis", "--out", out, "--force")
        run("verify", out)

    # --- synth -----------------------------------------------------------------

    def test_synth_refuses_folders_it_does_not_own(self):
        out = self.fresh("synth_out")
        os.makedirs(out)
        mine = os.path.join(out, "README.txt")
        with open(mine, "w") as f:
            f.write("my notes")
        proc = run("synth", "autoflow", "--out", out, expect=1)
        self.assertIn("is not empty and holds no output of panconvert synth", proc.stderr)
        self.assertEqual(os.listdir(out).count("README.txt"), 1)
        run("synth", "autoflow", "--out", out, "--force")
        with open(mine) as f:
            self.assertEqual(f.read(), "my notes")
        first = tree_hashes(out)
        run("synth", "autoflow", "--out", out)  # its own output: rewritten in place
        self.assertEqual(tree_hashes(out), first)
        proc = run("synth", "flyingchairs", "--out", out, expect=1)
        self.assertIn("holds a synthetic autoflow (asked: flyingchairs)", proc.stderr)
        self.assertEqual(tree_hashes(out), first)

    # --- identity: options that select samples re-plan -----------------------------

    def assert_replans(self, first, second, expect_kept_none=True):
        a = json.loads(run(*first).stdout)
        b = json.loads(run(*second).stdout)
        if expect_kept_none:
            self.assertEqual(b["shards_kept"], 0, (first, second))
            self.assertEqual(b["shards_written"], b["shards"])
        return a, b

    def test_root_rule_change_replans(self):
        real = self.small
        linked = self.fresh("linked_tree")
        os.makedirs(os.path.join(linked, "data"))
        for name in os.listdir(os.path.join(real, "data")):
            os.symlink(os.path.join(real, "data", name), os.path.join(linked, "data", name))
        shutil.copy(os.path.join(real, "FlyingChairs_train_val.txt"), linked)
        out = self.fresh("linked_out")
        a, b = self.assert_replans(chairs(linked, out),
                                   chairs(linked, out, "--follow-symlinks"))
        self.assertEqual(a["rejected_samples"], a["planned_samples"])
        self.assertEqual(b["rejected_samples"], 0)
        self.assertEqual(b["written_samples"], b["planned_samples"])

    def test_split_and_limit_changes_replan(self):
        out = self.fresh("split_out")
        self.assert_replans(chairs(self.small, out, "--split", "train"),
                            chairs(self.small, out, "--split", "val"))
        out = self.fresh("limit_out")
        a, b = self.assert_replans(chairs(self.small, out, "--limit", 10),
                                   chairs(self.small, out, "--limit", 20))
        self.assertEqual(b["planned_samples"], 20)
        # The same options again: everything kept.
        self.assertEqual(json.loads(run(*chairs(self.small, out, "--limit", 20)).stdout)
                         ["shards_kept"], b["shards"])

    def test_pair_options_and_pairs_file_content_replan(self):
        root = self.fresh("megadepth_tree")
        run("synth", "megadepth", "--out", root)
        out = self.fresh("megadepth_out")
        base = ["megadepth", "--root", root, "--out", out, "--progress", "none", "--json",
                "--shard-samples", 2]
        self.assert_replans(base, base + ["--max-overlap", "0.95"])
        pairs = os.path.join(self.tmp, "pairs.jsonl")
        run("pairs", "megadepth", "--root", root, "--out", pairs)
        out = self.fresh("megadepth_pairs_out")
        base = ["megadepth", "--root", root, "--out", out, "--progress", "none", "--json",
                "--shard-samples", 2, "--pairs-file", pairs]
        json.loads(run(*base).stdout)
        # Same pairs (same keys and plan otherwise), other content: re-planned.
        with open(pairs) as f:
            lines = [json.loads(line) for line in f]
        for line in lines:
            line["score"] = 0.5
        with open(pairs, "w") as f:
            f.write("".join(json.dumps(line) + "\n" for line in lines))
        again = json.loads(run(*base).stdout)
        self.assertEqual(again["shards_kept"], 0)
        with open(os.path.join(out, "plan.json")) as f:
            selection = json.load(f)["options"]["selection"]
        with open(pairs, "rb") as f:
            self.assertEqual(selection["pairs_file"]["sha256"],
                             hashlib.sha256(f.read()).hexdigest())


if __name__ == "__main__":
    e2e_util.main()
