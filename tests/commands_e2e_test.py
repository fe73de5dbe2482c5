#!/usr/bin/env python3
"""Commands behave like their siblings, through the binary (docs/cli.md).

A two-dataset corpus (FlyingChairs, CREStereo) built from a recipe; then
`build --check` on a recipe whose roots are partly missing or empty, verify /
inspect / validate / show on a corpus, a dataset folder and a shard file,
`inspect --keys`, nearest-key suggestions of `show`, and exit 2 for a missing
input path in every command that reads one.

    python3 tests/commands_e2e_test.py --panconvert build/tools/panconvert
"""

import io
import json
import os
import shutil
import tarfile

import numpy as np

import e2e_util
from e2e_util import run, synth_datasets


def recipe(datasets):
    return {"recipe_version": 1, "name": "siblings", "shard_samples": 2,
            "stages": ["stage2"],
            "datasets": [{"name": n, "root": "${PANCONVERT_DATA}/" + n,
                          "stages": ["stage2"]} for n in datasets]}


def verdicts(lines):
    """{dataset: verdict} of `validate CORPUS`'s per-dataset lines."""
    out = {}
    for line in lines:
        name, sep, rest = line.partition(": ")
        if sep and " - checked " in rest:
            out[name] = rest.split(" ")[0]
    return out


def negate_flow(shard):
    """Rewrites a tar shard with every flow negated (a u/v sign error)."""
    with tarfile.open(shard) as tar:
        members = [(m, tar.extractfile(m).read()) for m in tar]
    with tarfile.open(shard, "w", format=tarfile.USTAR_FORMAT) as tar:
        for member, data in members:
            if member.name.endswith(".flow.npy"):
                out = io.BytesIO()
                np.save(out, -np.load(io.BytesIO(data)))
                data = out.getvalue()
                member.size = len(data)
            tar.addfile(member, io.BytesIO(data))


class CommandsEndToEnd(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.data = os.path.join(cls.tmp, "data")
        cls.env = synth_datasets(cls.data, ("flyingchairs", "crestereo"), seed=3)
        cls.recipe = cls.write_recipe("ok.json", recipe(["flyingchairs", "crestereo"]))
        cls.corpus = os.path.join(cls.tmp, "corpus")
        run("build", cls.recipe, "--out", cls.corpus, "--progress", "none",
            "--threads", 2, env=cls.env)
        with open(os.path.join(cls.corpus, "flyingchairs", "index.json")) as f:
            url = json.load(f)["shardlist"][0]["url"]
        cls.shard = os.path.join(cls.corpus, "flyingchairs", url)

    @classmethod
    def write_recipe(cls, name, doc):
        path = os.path.join(cls.tmp, name)
        with open(path, "w") as f:
            json.dump(doc, f)
        return path

    def test_build_check_lists_every_missing_or_empty_root(self):
        os.makedirs(os.path.join(self.data, "fallingthings"), exist_ok=True)
        path = self.write_recipe("partial.json", recipe(
            ["flyingchairs", "tartanair", "crestereo", "fallingthings"]))
        out = os.path.join(self.tmp, "check_out")
        os.makedirs(os.path.join(out, "crestereo"), exist_ok=True)
        with open(os.path.join(out, "crestereo", "rejects.jsonl"), "w") as f:
            f.write('{"key": "a"}\n{"key": "b"}\n{"key": "c"}\n')
        proc = run("build", path, "--out", out, "--check", expect=2, env=self.env)
        lines = proc.stdout.splitlines()
        self.assertIn("2 of 4 datasets cannot be built", proc.stdout)
        self.assertIn(os.path.join(self.data, "tartanair") + ": no such folder", proc.stdout)
        self.assertIn(os.path.join(self.data, "fallingthings") + ": the folder is empty",
                      proc.stdout)
        header = next(line for line in lines if line.startswith("dataset"))
        self.assertEqual(header.split(),
                         ["dataset", "root", "flow", "stereo", "posed", "rejects", "missing"])
        crestereo = next(line for line in lines if line.startswith("crestereo "))
        self.assertEqual(crestereo.split()[-2:], ["3", "-"])  # rejects so far, not missing
        doc = json.loads(run("build", path, "--out", out, "--check", "--json",
                             expect=2, env=self.env).stdout)
        self.assertFalse(doc["ok"])
        self.assertEqual([m["dataset"] for m in doc["missing"]], ["tartanair", "fallingthings"])
        rows = {d["dataset"]: d for d in doc["datasets"]}
        chairs = json.loads(run("inspect", os.path.join(self.corpus, "flyingchairs"),
                                "--json").stdout)
        self.assertEqual(rows["flyingchairs"]["samples"]["flow"], chairs["num_samples"])
        self.assertGreater(rows["crestereo"]["samples"]["stereo"], 0)
        self.assertEqual(rows["crestereo"]["rejects"], 3)
        # Every root present: exit 0, and nothing is written.
        proc = run("build", self.recipe, "--out", os.path.join(self.tmp, "none"),
                   "--check", env=self.env)
        self.assertIn("ready to build", proc.stdout)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "none")))

    def test_validate_takes_corpus_dataset_and_shard_file(self):
        proc = run("validate", self.corpus)
        lines = proc.stdout.splitlines()
        self.assertEqual(len(lines), 3, proc.stdout)  # one line per dataset, a total
        self.assertEqual(verdicts(lines), {"flyingchairs": "pass", "crestereo": "pass"})
        self.assertIn("2 datasets", lines[2])
        report = json.loads(run("validate", os.path.join(self.corpus, "corpus.json"),
                                "--json").stdout)
        self.assertEqual(sorted(d["name"] for d in report["datasets"]),
                         ["crestereo", "flyingchairs"])
        run("validate", os.path.join(self.corpus, "crestereo"))
        one = json.loads(run("validate", self.shard, "--json").stdout)
        self.assertEqual(one["datasets"][0]["checked"],
                         json.loads(run("inspect", self.shard, "--json").stdout)["num_samples"])
        # One dataset with a sign error: its line says fail, exit 4.
        bad = os.path.join(self.tmp, "bad_corpus")
        shutil.copytree(self.corpus, bad)
        folder = os.path.join(bad, "flyingchairs")
        for name in os.listdir(folder):
            if name.endswith(".tar"):
                negate_flow(os.path.join(folder, name))
        proc = run("validate", bad, expect=4)
        self.assertEqual(verdicts(proc.stdout.splitlines()),
                         {"flyingchairs": "fail", "crestereo": "pass"}, proc.stdout)
        # verify of the same corpus: the rewritten shards fail their sha256.
        self.assertIn("BAD  flyingchairs/", run("verify", bad, expect=4).stdout)

    def test_verify_and_inspect_take_a_shard_file(self):
        proc = run("verify", self.shard)
        self.assertIn("1 of 1 shard verified", proc.stdout)
        report = json.loads(run("inspect", self.shard, "--json").stdout)
        self.assertEqual(report["num_shards"], 1)
        self.assertEqual(list(report["samples"]), ["flyingchairs"])
        corpus = json.loads(run("inspect", self.corpus, "--json").stdout)
        self.assertEqual(sorted(corpus["samples"]), ["crestereo", "flyingchairs"])
        # An index that does not parse is malformed input (2), not a failed check.
        broken = os.path.join(self.tmp, "broken")
        shutil.copytree(os.path.join(self.corpus, "crestereo"), broken)
        with open(os.path.join(broken, "index.json"), "w") as f:
            f.write("{not json")
        for command in ("verify", "inspect", "validate"):
            proc = run(command, broken, expect=2)
            self.assertIn("index.json", proc.stdout + proc.stderr, command)

    def test_inspect_keys_and_show_suggests_the_nearest(self):
        keys = run("inspect", self.corpus, "--keys").stdout.split()
        as_json = json.loads(run("inspect", self.corpus, "--keys", "--json").stdout)
        self.assertEqual(keys, as_json)
        with open(os.path.join(self.corpus, "corpus.json")) as f:
            self.assertEqual(len(keys), json.load(f)["num_samples"])
        self.assertEqual(len(set(keys)), len(keys))
        shard_keys = run("inspect", self.shard, "--keys").stdout.split()
        self.assertEqual(shard_keys, keys[:len(shard_keys)])
        key = keys[0]
        run("show", self.corpus, key, "--out", os.path.join(self.tmp, "panel.png"))
        typo = key[:-1] + ("x" if key[-1] != "x" else "y")
        proc = run("show", self.corpus, typo, "--out", os.path.join(self.tmp, "p.png"),
                   expect=2)
        self.assertIn(f"no sample with key '{typo}'; nearest keys: {key}", proc.stderr)
        suggested = proc.stderr.split("nearest keys: ")[1].strip().split(", ")
        self.assertLessEqual(len(suggested), 5)
        self.assertTrue(set(suggested) <= set(keys))
        proc = run("show", self.shard, "q", "--out", os.path.join(self.tmp, "p.png"),
                   expect=2)
        self.assertIn("--keys` lists all", proc.stderr)

    def test_missing_input_path_exits_2_in_every_command(self):
        missing = os.path.join(self.tmp, "does_not_exist")
        out = os.path.join(self.tmp, "unused_out")
        commands = [
            ["verify", missing], ["verify", missing, "--json"],
            ["inspect", missing], ["inspect", missing, "--keys"],
            ["validate", missing], ["show", missing, "k", "--out", out + ".png"],
            ["infer", missing, "--matcher", "dis"],
            ["info", missing],
            ["build", missing + ".json", "--out", out],
            ["build", missing + ".json", "--out", out, "--check"],
            ["flyingchairs", "--root", missing, "--out", out],
            ["pairs", "hypersim", "--root", missing, "--out", out + ".jsonl"],
        ]
        for args in commands:
            proc = run(*args, expect=2)
            self.assertIn(missing, proc.stderr, args)
            self.assertTrue(proc.stderr.startswith("error: "), (args, proc.stderr))
        self.assertFalse(os.path.exists(out))


if __name__ == "__main__":
    e2e_util.main()
