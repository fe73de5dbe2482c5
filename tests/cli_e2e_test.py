#!/usr/bin/env python3
"""The command line as a user meets it, through the binary: progress of every
long command (`--progress json` lines ending at done == total, nothing off a
terminal with `auto`), Ctrl-C during `validate` and `synth` (exit 130, how far
it got, no leftovers), typos and invalid values named with the nearest valid
word, help texts with defaults and examples, and summaries that read well
(docs/cli.md).

    python3 tests/cli_e2e_test.py --panconvert build/tools/panconvert
"""

import json
import os
import re
import signal
import subprocess

import e2e_util
from e2e_util import run, tool_for


def progress_lines(stderr):
    """The --progress json lines of stderr (every line must be one)."""
    lines = [json.loads(line) for line in stderr.splitlines() if line.strip()]
    for line in lines:
        for key in ("label", "unit", "done", "total", "rejects", "per_second",
                    "eta_seconds", "elapsed_seconds"):
            assert key in line, f"{key} missing from {line}"
    return lines


def interrupt_at_first_progress(args):
    """Starts panconvert ARGS --progress json, sends SIGINT once the first
    progress line arrives; returns (exit code, stderr)."""
    with subprocess.Popen([tool_for(args), *map(str, args), "--progress",
                           "json"], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True) as proc:
        first = proc.stderr.readline()
        assert first.startswith("{"), first
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        return proc.wait(timeout=120), first + rest


class Cli(e2e_util.ScratchTestCase):
    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.root = os.path.join(cls.tmp, "chairs")
        run("synth", "flyingchairs", "--out", cls.root, "--sequences", 4,
            "--frames", 4)
        cls.shards = os.path.join(cls.tmp, "shards")
        run("flyingchairs", "--root", cls.root, "--out", cls.shards,
            "--shard-samples", 4, "--progress", "none")

    def assert_progress(self, args, unit):
        lines = progress_lines(run(*args, "--progress", "json").stderr)
        self.assertTrue(lines, f"no progress from {args}")
        self.assertEqual({line["unit"] for line in lines}, {unit}, args)
        self.assertEqual(lines[-1]["done"], lines[-1]["total"], args)
        self.assertGreater(lines[-1]["total"], 0, args)
        done = [line["done"] for line in lines]
        self.assertEqual(done, sorted(done), args)
        return lines

    def test_every_long_command_reports_json_progress(self):
        self.assert_progress(["validate", self.shards], "samples")
        self.assert_progress(["infer", self.shards, "--matcher", "dis",
                              "--limit", 2], "samples")
        lines = self.assert_progress(["verify", self.shards], "shards")
        with open(os.path.join(self.shards, "index.json")) as f:
            shards = len(json.load(f)["shardlist"])
        self.assertEqual(lines[-1]["total"], shards)
        self.assert_progress(["inspect", self.shards], "samples")
        self.assert_progress(["synth", "flyingchairs", "--out",
                              os.path.join(self.tmp, "synth-progress")],
                             "frames")
        self.assert_progress(["flyingchairs", "--root", self.root, "--out",
                              os.path.join(self.tmp, "convert-progress"),
                              "--limit", 4], "samples")

    def test_pairs_and_build_planning_report_progress(self):
        mega = os.path.join(self.tmp, "megadepth")
        run("synth", "megadepth", "--out", mega, "--sequences", 2)
        self.assert_progress(["pairs", "megadepth", "--root", mega, "--out",
                              os.path.join(self.tmp, "pairs.jsonl")], "scenes")
        hypersim = os.path.join(self.tmp, "hypersim")
        run("synth", "hypersim", "--out", hypersim)
        self.assert_progress(["pairs", "hypersim", "--root", hypersim, "--out",
                              os.path.join(self.tmp, "hypersim.jsonl")],
                             "views")
        # A conversion's pair selection reports views and stops on SIGINT.
        # The signal may land after every view was scored: then the
        # conversion stops instead; either way nothing is published.
        out = os.path.join(self.tmp, "hypersim-interrupted")
        code, stderr = interrupt_at_first_progress(
            ["hypersim", "--root", hypersim, "--out", out, "--threads", 1])
        self.assertEqual(code, 130, stderr)
        self.assertIn('"label":"hypersim planning"', stderr)
        self.assertRegex(stderr, r"interrupted: (\d+ of \d+ views scored while "
                                 r"planning; nothing written|0 of \d+ shards "
                                 r"complete)")
        published = os.listdir(out) if os.path.isdir(out) else []
        self.assertFalse([n for n in published if n.endswith(".tar")])
        recipe = os.path.join(self.tmp, "recipe.json")
        with open(recipe, "w") as f:
            json.dump({"recipe_version": 1, "name": "cli", "seed": 0,
                       "shard_samples": 8,
                       "datasets": [{"name": "flyingchairs", "root": self.root,
                                     "tasks": ["flow"], "limit": 4}]}, f)
        stderr = run("build", recipe, "--out", os.path.join(self.tmp, "corpus"),
                     "--progress", "json").stderr
        lines = progress_lines(stderr)
        plan = [line for line in lines if line["label"] == "plan"]
        self.assertEqual(plan[-1]["unit"], "datasets")
        self.assertEqual((plan[-1]["done"], plan[-1]["total"]), (1, 1))
        convert = [line for line in lines if line["label"] == "flyingchairs"]
        self.assertEqual(convert[-1]["done"], convert[-1]["total"])

    def test_auto_progress_off_a_terminal_prints_nothing(self):
        for args in (["validate", self.shards], ["verify", self.shards],
                     ["inspect", self.shards]):
            proc = run(*args, "--progress", "auto")
            self.assertEqual(proc.stderr, "", args)

    def test_sigint_during_validate_stops_with_130_and_says_how_far(self):
        code, stderr = interrupt_at_first_progress(
            ["validate", self.shards, "--threads", 1])
        self.assertEqual(code, 130, stderr)
        match = re.search(r"interrupted: (\d+) of 16 samples validated", stderr)
        self.assertTrue(match, stderr)
        self.assertLess(int(match.group(1)), 16)

    def test_sigint_during_synth_leaves_no_dataset_file(self):
        out = os.path.join(self.tmp, "synth-interrupted")
        code, stderr = interrupt_at_first_progress(
            ["synth", "flyingchairs", "--out", out, "--sequences", 4,
             "--frames", 4])
        self.assertEqual(code, 130, stderr)
        self.assertRegex(stderr, r"interrupted: \d+ of 16 frames written; "
                                 r"nothing written to ")
        # The generator wrote into a staging folder that is gone; only the
        # folder's lock file remains.
        self.assertEqual(os.listdir(out), [".panconvert.lock"])

    def test_typos_name_the_unknown_word_and_the_nearest_valid_one(self):
        proc = run("flyingchair", "--root", self.root, "--out", "x", expect=1)
        self.assertIn("unknown command 'flyingchair'; did you mean "
                      "'flyingchairs'?", proc.stderr)
        proc = run("flyingchairs", "--root", self.root, "--outt", "x", expect=1)
        self.assertIn("unknown option '--outt' for 'flyingchairs'; did you "
                      "mean '--out'?", proc.stderr)
        proc = run("validate", self.shards, "--sampel", 3, expect=1)
        self.assertIn("did you mean '--sample'?", proc.stderr)

    def test_negative_counts_are_rejected_naming_the_option(self):
        out = os.path.join(self.tmp, "never")
        for args, option in (
                (["flyingchairs", "--root", self.root, "--out", out,
                  "--limit", -1], "--limit"),
                (["flyingchairs", "--root", self.root, "--out", out,
                  "--shard-samples", 0], "--shard-samples"),
                (["validate", self.shards, "--sample", -1], "--sample"),
                (["inspect", self.shards, "--limit", -1], "--limit"),
                (["infer", self.shards, "--matcher", "dis", "--limit", -2],
                 "--limit"),
                (["synth", "flyingchairs", "--out", out, "--frames", -3],
                 "--frames")):
            proc = run(*args, expect=1)
            self.assertIn(option, proc.stderr, args)
        self.assertFalse(os.path.exists(out))

    def test_help_shows_defaults_examples_and_only_the_readers_options(self):
        chairs = run("flyingchairs", "--help").stdout
        self.assertIn("--shard-samples UINT:POSITIVE=1000", chairs)
        self.assertIn("--progress TEXT:{auto,bar,json,none}=auto", chairs)
        self.assertIn("Examples:\n  panconvert synth flyingchairs", chairs)
        self.assertIn("--split-file", chairs)
        for absent in ("--pass", "--camera", "--exclusion-file"):
            self.assertNotIn(absent, chairs)
        things = run("flyingthings3d", "--help").stdout
        self.assertIn("--exclusion-file", things)
        self.assertIn("--pass", things)
        self.assertNotIn("--split-file", things)
        for command in ("validate", "verify", "inspect", "infer", "synth",
                        "pairs", "build", "bench", "list", "info", "show"):
            text = run(command, "--help").stdout
            self.assertIn("Example", text, command)

    def test_summaries_read_well(self):
        out = os.path.join(self.tmp, "one-shard")
        args = ["flyingchairs", "--root", self.root, "--out", out, "--split",
                "train", "--limit", 1, "--progress", "none"]
        first = run(*args).stdout
        self.assertIn(": 1 shard (0 kept, 1 written), 1 sample (1 written, "
                      "0 kept), 0 rejected in ", first)
        self.assertRegex(first, r" in \d+\.\d\d s -> ")
        again = run(*args).stdout
        self.assertIn("1 shard (1 kept, 0 written), 1 sample (0 written, 1 "
                      "kept)", again)
        inspect = run("inspect", self.shards).stdout
        self.assertRegex(inspect, r"^16 samples in \d+ shards\n")
        order = re.findall(r" (p50|p90|p99|p99\.9|max)=", inspect)
        self.assertEqual(order, ["p50", "p90", "p99", "p99.9", "max"])

    def test_bench_quick_says_its_timings_are_not_measurements(self):
        proc = run("bench", "--quick", "--only", "kernels", "--python",
                   "/nonexistent/python3", "--work-dir",
                   os.path.join(self.tmp, "bench"), "--progress", "json")
        self.assertIn("timings are not measurements", proc.stdout)
        # No bar line, met or missed: nothing of a smoke run is judged.
        self.assertNotRegex(proc.stdout, r"(?m)^  (ok|MISSED) ")
        self.assertNotRegex(proc.stdout, r" (<=|>=) \d")
        lines = progress_lines(proc.stderr)
        self.assertEqual(lines[-1]["unit"], "kernels")
        self.assertEqual(lines[-1]["done"], lines[-1]["total"])
        run("bench", "--quick", "--check", expect=1)


if __name__ == "__main__":
    e2e_util.main(synth_from_env=True)
