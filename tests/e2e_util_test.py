#!/usr/bin/env python3
"""The helpers of the end-to-end tests (tests/e2e_util.py): a wrong exit code
fails naming the command, the scratch folder goes away also when a test
class's setUpClass fails, output trees hash without the lock file, and
`synth` is taken from PANCONVERT_SYNTH_TOOL only where a test allows it.

    python3 tests/e2e_util_test.py
"""

import os
import sys
import tempfile
import unittest

import e2e_util


class RunProcess(unittest.TestCase):
    def test_wrong_exit_code_names_the_command_and_its_output(self):
        script = "import sys; print('out'); print('err', file=sys.stderr); sys.exit(3)"
        with self.assertRaises(AssertionError) as caught:
            e2e_util.run_process(sys.executable, "-c", script, name="the tool")
        message = str(caught.exception)
        self.assertIn("the tool: exit 3, expected 0", message)
        self.assertIn("stdout:\nout", message)
        self.assertIn("stderr:\nerr", message)
        proc = e2e_util.run_process(sys.executable, "-c", script, expect=3)
        self.assertEqual(proc.stdout, "out\n")
        self.assertEqual(e2e_util.run_process(sys.executable, "-c", script,
                                              expect=None).returncode, 3)


class Scratch(unittest.TestCase):
    def test_folder_is_removed_after_a_failed_set_up(self):
        made = []

        class Failing(e2e_util.ScratchTestCase):
            @classmethod
            def setUpClass(cls):
                super().setUpClass()
                made.append(cls.tmp)
                raise RuntimeError("set-up failed")

            def test_nothing(self):
                pass

        result = unittest.TestResult()
        unittest.defaultTestLoader.loadTestsFromTestCase(Failing).run(result)
        self.assertEqual(len(result.errors), 1)
        self.assertEqual(len(made), 1)
        self.assertTrue(os.path.basename(made[0]).startswith("panconvert_e2e_util_"))
        self.assertFalse(os.path.exists(made[0]))


class TreeHashes(unittest.TestCase):
    def test_every_file_below_the_root_but_the_lock(self):
        with tempfile.TemporaryDirectory() as root:
            os.makedirs(os.path.join(root, "sub"))
            for name, text in (("a", b"1"), ("sub/b", b"2"), (e2e_util.LOCK, b"123")):
                with open(os.path.join(root, name), "wb") as f:
                    f.write(text)
            hashes = e2e_util.tree_hashes(root)
        self.assertEqual(sorted(hashes), ["a", os.path.join("sub", "b")])
        self.assertEqual(hashes["a"], "6b86b273ff34fce19d6b804eff5a3f57"
                                      "47ada4eaa22f1d49c01e52ddb7875b4b")


class ToolFor(unittest.TestCase):
    def setUp(self):
        self.saved = (e2e_util.PANCONVERT, e2e_util._SYNTH_FROM_ENV,
                      os.environ.get("PANCONVERT_SYNTH_TOOL"))
        e2e_util.PANCONVERT = "/build/panconvert"
        os.environ["PANCONVERT_SYNTH_TOOL"] = "/release/panconvert"

    def tearDown(self):
        e2e_util.PANCONVERT, e2e_util._SYNTH_FROM_ENV, tool = self.saved
        if tool is None:
            os.environ.pop("PANCONVERT_SYNTH_TOOL")
        else:
            os.environ["PANCONVERT_SYNTH_TOOL"] = tool

    def test_synth_from_the_environment_only_where_allowed(self):
        e2e_util._SYNTH_FROM_ENV = False
        self.assertEqual(e2e_util.tool_for(("synth", "flyingchairs")), "/build/panconvert")
        e2e_util._SYNTH_FROM_ENV = True
        self.assertEqual(e2e_util.tool_for(("synth", "flyingchairs")), "/release/panconvert")
        self.assertEqual(e2e_util.tool_for(("verify", "x")), "/build/panconvert")


if __name__ == "__main__":
    unittest.main(verbosity=2)
