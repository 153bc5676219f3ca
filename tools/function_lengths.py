#!/usr/bin/env python3
"""Function lengths in C++ sources: lists every function body longer than --max lines.

    tools/function_lengths.py [--max 150] [--show 120] PATH...

PATHs are files or directories (searched for *.cpp, *.hpp, *.h, *.cc). A function body is a
brace block opened after a closing parenthesis (optionally followed by const, noexcept,
override, final, mutable or a trailing return type) that is not an if/for/while/switch/catch
block and not inside another function; lambdas inside a function count towards it. Comments,
string and character literals and raw strings are blanked first, so their braces do not count.
Exit status 1 when a function is longer than --max, else 0.
"""
import argparse
import pathlib
import re
import sys

SUFFIXES = {".cpp", ".hpp", ".h", ".cc"}
FUNCTION_TAIL = re.compile(
    r"\)\s*(const|noexcept|override|final|mutable|->\s*[\w:<>,\s\*&]+)*\s*$")
CONTROL = re.compile(r"\b(if|for|while|switch|catch)\s*\(.*\)\s*$")


def blank_literals(src):
    """The source with comments and literals replaced by spaces (newlines kept)."""
    out = []
    i, n = 0, len(src)
    while i < n:
        if src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
        elif src.startswith("/*", i):
            j = src.find("*/", i + 2)
            j = n if j < 0 else j + 2
        elif src.startswith('R"', i) and (i == 0 or not (src[i - 1].isalnum() or src[i - 1] == "_")):
            k = src.find("(", i)
            delim = ")" + src[i + 2:k] + '"'
            j = src.find(delim, k)
            j = n if j < 0 else j + len(delim)
        elif src[i] in "\"'" and not (src[i] == "'" and i > 0 and src[i - 1].isalnum()):
            quote = src[i]
            j = i + 1
            while j < n and src[j] != quote and src[j] != "\n":
                j += 2 if src[j] == "\\" else 1
            j = min(n, j + 1)
        else:
            out.append(src[i])
            i += 1
            continue
        out.append(re.sub(r"[^\n]", " ", src[i:j]))
        i = j
    return "".join(out)


def function_lengths(text):
    """[(lines, first line)] of every function body in `text`."""
    s = blank_literals(text)
    stack = []  # (is_function, line)
    found = []
    line = 1
    for i, c in enumerate(s):
        if c == "\n":
            line += 1
        elif c == "{":
            before = s[max(0, i - 300):i].rstrip()
            last_line = before.split("\n")[-1]
            is_function = bool(FUNCTION_TAIL.search(before)) and not CONTROL.search(last_line)
            inside = any(f for f, _ in stack)
            stack.append((is_function and not inside, line))
        elif c == "}" and stack:
            is_function, first = stack.pop()
            if is_function:
                found.append((line - first + 1, first))
    return found


def sources(paths):
    for p in map(pathlib.Path, paths):
        if p.is_dir():
            yield from sorted(f for f in p.rglob("*") if f.suffix in SUFFIXES and f.is_file())
        else:
            yield p


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--max", type=int, default=150, help="longest allowed body (lines)")
    ap.add_argument("--show", type=int, default=None,
                    help="also list bodies of at least this many lines")
    args = ap.parse_args(argv)
    show = args.max + 1 if args.show is None else args.show
    rows = []
    for f in sources(args.paths):
        try:
            text = f.read_text()
        except (OSError, UnicodeDecodeError) as e:
            print(f"function_lengths: cannot read {f}: {e}", file=sys.stderr)
            return 2
        rows += [(n, str(f), first) for n, first in function_lengths(text) if n >= show]
    too_long = 0
    for n, f, first in sorted(rows, reverse=True):
        mark = "TOO LONG" if n > args.max else ""
        too_long += n > args.max
        print(f"{n:5d} lines  {f}:{first}  {mark}".rstrip())
    if too_long:
        print(f"function_lengths: {too_long} function(s) longer than {args.max} lines",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
