"""Tests of bench/progress.py: a line redrawn in place on a terminal, nothing elsewhere."""

import io
import os
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import progress  # noqa: E402


class Tty(io.StringIO):
    def isatty(self):
        return True


class ProgressTest(unittest.TestCase):
    def test_nothing_without_a_terminal(self):
        err, out = io.StringIO(), io.StringIO()
        sys.stdout, saved = out, sys.stdout
        try:
            with progress.Progress("runs", 3, stream=err) as p:
                p.update(1, "seed 1")
                time.sleep(3 * progress.REFRESH_S)
                p.say("seed 1: no fall")
        finally:
            sys.stdout = saved
        self.assertEqual(err.getvalue(), "")
        self.assertEqual(out.getvalue(), "seed 1: no fall\n")
        self.assertTrue(p.text().startswith("runs 1/3 seed 1 ("), p.text())

    def test_a_terminal_gets_the_line_redrawn_and_cleared(self):
        err, out = Tty(), io.StringIO()
        sys.stdout, saved = out, sys.stdout
        try:
            with progress.Progress("runs", 3, stream=err) as p:
                p.update(2, "seed 2")
                time.sleep(3 * progress.REFRESH_S)
                p.say("seed 2: no fall")
                with p.quiet():
                    before = len(err.getvalue())
                    time.sleep(3 * progress.REFRESH_S)
                    self.assertEqual(len(err.getvalue()), before, "no redraw while quiet")
        finally:
            sys.stdout = saved
        text = err.getvalue()
        self.assertIn("\rruns 2/3 seed 2 (", text)
        self.assertTrue(text.endswith("\r\x1b[K"), repr(text[-20:]))
        self.assertEqual(out.getvalue(), "seed 2: no fall\n")


if __name__ == "__main__":
    unittest.main()
