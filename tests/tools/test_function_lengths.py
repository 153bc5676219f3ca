"""tools/function_lengths.py: what counts as a function body, and the repository's sources."""
import os
import pathlib
import subprocess
import sys
import tempfile
import unittest

ROOT = pathlib.Path(os.environ.get("DPLAN_SOURCE_DIR", pathlib.Path(__file__).parents[2]))
sys.path.insert(0, str(ROOT / "tools"))
import function_lengths as fl  # noqa: E402


def body(n):
    return "".join(f"  x += {i};\n" for i in range(n))


class FunctionLengthsTest(unittest.TestCase):
    def test_counts_a_function_from_brace_to_brace(self):
        text = "int f(int x) {\n" + body(3) + "  return x;\n}\n"
        self.assertEqual(fl.function_lengths(text), [(6, 1)])

    def test_control_blocks_and_lambdas_belong_to_their_function(self):
        text = ("void f() {\n  if (a) {\n    b();\n  }\n  auto g = [](int y) {\n"
                "    return y;\n  };\n  for (;;) {\n  }\n}\n")
        self.assertEqual(fl.function_lengths(text), [(10, 1)])

    def test_methods_with_qualifiers_and_trailing_returns(self):
        text = ("struct S {\n  int a() const {\n    return 1;\n  }\n"
                "  auto b() -> int {\n    return 2;\n  }\n};\n")
        self.assertEqual(sorted(fl.function_lengths(text)), [(3, 2), (3, 5)])

    def test_braces_in_comments_and_literals_do_not_count(self):
        text = ('void f() {\n  // }\n  const char* s = "}{";\n  char c = \'}\';\n'
                '  auto r = R"x(})x";\n  /* { */\n}\n')
        self.assertEqual(fl.function_lengths(text), [(7, 1)])

    def test_exit_status_flags_a_long_function(self):
        with tempfile.TemporaryDirectory() as d:
            src = pathlib.Path(d) / "long.cpp"
            src.write_text("void f() {\n" + body(160) + "}\nvoid g() {\n" + body(5) + "}\n")
            out = subprocess.run([sys.executable, str(ROOT / "tools" / "function_lengths.py"),
                                  "--max", "150", d], capture_output=True, text=True)
            self.assertEqual(out.returncode, 1, out.stdout + out.stderr)
            self.assertIn("162 lines", out.stdout)
            self.assertIn("long.cpp:1", out.stdout)
            self.assertNotIn("long.cpp:163", out.stdout)
            ok = subprocess.run([sys.executable, str(ROOT / "tools" / "function_lengths.py"),
                                 "--max", "200", d], capture_output=True, text=True)
            self.assertEqual(ok.returncode, 0, ok.stdout + ok.stderr)

    def test_no_function_in_the_sources_is_longer_than_150_lines(self):
        paths = [str(ROOT / p) for p in ("src", "apps", "python")]
        out = subprocess.run([sys.executable, str(ROOT / "tools" / "function_lengths.py"),
                              "--max", "150", *paths], capture_output=True, text=True)
        self.assertEqual(out.returncode, 0, "functions over 150 lines (break them into named "
                         "steps):\n" + out.stdout + out.stderr)


if __name__ == "__main__":
    unittest.main()
