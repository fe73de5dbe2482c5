#!/usr/bin/env python3
"""End to end of a corpus build through the binary.

Synthesises every dataset of manifests/synthetic-mini.json, builds the recipe
in one process and as 3 workers + the index step (byte-identical trees), kills
a build at random points and resumes it (identical again), validates the
augmented stereo datasets, reads the corpus with examples/corpus_loader.py
(PyTorch weighted mixing) where torch is installed, and checks the exit codes
of bad recipes and a missing worker.

    python3 tests/build_e2e_test.py --panconvert build/tools/panconvert --source .
"""

import argparse
import functools
import json
import os
import random
import signal
import subprocess
import time

import e2e_util
from e2e_util import synth_datasets, tree_hashes

SOURCE = None
# A build of the whole recipe under the sanitizers takes minutes.
run = functools.partial(e2e_util.run, timeout=900)


class BuildEndToEnd(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.recipe = os.path.join(SOURCE, "manifests", "synthetic-mini.json")
        with open(cls.recipe) as f:
            cls.names = [d["name"] for d in json.load(f)["datasets"]]
        cls.env = synth_datasets(os.path.join(cls.tmp, "data"), cls.names, seed=1)
        cls.single = os.path.join(cls.tmp, "single")
        start = time.monotonic()
        run("build", cls.recipe, "--out", cls.single, "--progress", "none",
            "--threads", 2, env=cls.env)
        cls.build_seconds = time.monotonic() - start

    def build(self, out, *extra, expect=0):
        return run("build", self.recipe, "--out", out, "--progress", "none",
                   *extra, expect=expect, env=self.env)

    def test_corpus_index(self):
        with open(os.path.join(self.single, "corpus.json")) as f:
            corpus = json.load(f)
        self.assertEqual([d["name"] for d in corpus["datasets"]], self.names)
        for d in corpus["datasets"]:
            self.assertGreater(d["num_samples"], 0, d["name"])
            for shard in d["shardlist"]:
                self.assertTrue(os.path.isfile(os.path.join(self.single, shard["url"])))
        self.assertEqual(
            sorted(corpus["stages"]["stage3"]["datasets"]),
            ["crestereo", "flyingthings3d", "hypersim", "monkaa", "vkitti2"])
        p = corpus["stages"]["stage2"]["probability"]
        self.assertAlmostEqual(sum(p.values()), 1.0, places=12)
        print(f"\nsynthetic-mini: {corpus['num_samples']} samples from "
              f"{len(corpus['datasets'])} datasets in {self.build_seconds:.1f} s")

    def test_three_workers_then_index_equal_one_process(self):
        out = os.path.join(self.tmp, "split")
        for worker in (1, 0):
            self.build(out, "--worker-index", worker, "--num-workers", 3)
        proc = self.build(out, "--index", expect=3)
        self.assertIn("run the missing workers first", proc.stderr)
        self.build(out, "--worker-index", 2, "--num-workers", 3)
        self.build(out, "--index")
        self.assertEqual(tree_hashes(self.single), tree_hashes(out))

    def test_killed_builds_resume_to_identical_bytes(self):
        out = os.path.join(self.tmp, "killed")
        rng = random.Random(3)
        for trial in range(3):
            proc = subprocess.Popen(
                [e2e_util.PANCONVERT, "build", self.recipe, "--out", out,
                 "--progress", "none", "--threads", "2"], env=self.env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(0.2, max(0.3, 0.8 * self.build_seconds)))
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        self.build(out)
        self.assertEqual(tree_hashes(self.single), tree_hashes(out))

    def test_augmented_stereo_validates(self):
        for name in ("crestereo", "fallingthings"):
            shards = os.path.join(self.single, name)
            proc = run("validate", shards, "--json")
            report = json.loads(proc.stdout)
            for d in report["datasets"]:
                self.assertNotEqual(d["verdict"], "fail", d)
            run("show", shards, self.first_key(shards), "--out",
                       os.path.join(self.tmp, name + ".png"))

    def first_key(self, shards):
        import tarfile
        with open(os.path.join(shards, "index.json")) as f:
            url = json.load(f)["shardlist"][0]["url"]
        with tarfile.open(os.path.join(shards, url)) as tar:
            return tar.next().name.split(".")[0]

    def test_pytorch_loader_mixes_datasets(self):
        python = "/usr/bin/python3"
        probe = subprocess.run([python, "-c", "import torch, numpy"],
                               capture_output=True)
        if probe.returncode != 0:
            self.skipTest("python3-torch / python3-numpy not installed")
        proc = subprocess.run(
            [python, os.path.join(SOURCE, "examples", "corpus_loader.py"),
             self.single, "--stage", "stage2", "--batches", "40"],
            capture_output=True, text=True, timeout=300)
        self.assertEqual(proc.returncode, 0, proc.stderr[-3000:])
        result = json.loads(proc.stdout)
        self.assertEqual(result["samples"], 40)
        self.assertGreater(len(result["datasets"]), 3, result)

    def test_bad_recipes_name_the_field(self):
        bad = os.path.join(self.tmp, "bad.json")
        with open(self.recipe) as f:
            doc = json.load(f)
        doc["datasets"][2]["tasks"] = ["flow", "pose"]
        with open(bad, "w") as f:
            json.dump(doc, f)
        proc = run("build", bad, "--out", os.path.join(self.tmp, "bad"),
                   expect=1, env=self.env)
        self.assertIn("datasets[2].tasks[1]: unknown task 'pose'", proc.stderr)
        env = {k: v for k, v in self.env.items() if k != "PANCONVERT_DATA"}
        proc = run("build", self.recipe, "--out", os.path.join(self.tmp, "bad"),
                   "--check", expect=1, env=env)
        self.assertIn("variable PANCONVERT_DATA is not set", proc.stderr)


def main():
    global SOURCE
    parser = argparse.ArgumentParser()
    parser.add_argument("--source", required=True)
    args, rest = e2e_util.parse_arguments(parser, synth_from_env=True)
    SOURCE = os.path.abspath(args.source)
    e2e_util.run_tests(rest)


if __name__ == "__main__":
    main()
