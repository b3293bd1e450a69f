#!/usr/bin/env python3
"""Checks the size rule of the codebase: no Rust file over --file-limit lines, no function over
--fn-limit lines (from its `fn` line to its closing brace, comments included). Reads the files git
tracks (or the paths given). Prints each file or function over its limit; exit code 1 if any.

    python3 .ci/check_sizes.py [--file-limit 1000] [--fn-limit 120] [PATH...]
"""
import argparse
import os
import re
import subprocess
import sys

FN = re.compile(r'^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+"C"\s+)?fn\s+(\w+)')


def code_of(line):
    """The line without string and char literals and `//` comments (enough to count braces)."""
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "' '", line)
    i = line.find('//')
    return line if i < 0 else line[:i]


def functions(lines):
    """(name, first line number, length) of every function with a body."""
    for i, line in enumerate(lines):
        m = FN.match(line)
        if not m:
            continue
        depth, started, j = 0, False, i
        while j < len(lines):
            s = code_of(lines[j])
            if not started and ';' in s and '{' not in s:
                break  # a declaration without a body (trait method, extern)
            for ch in s:
                if ch == '{':
                    depth, started = depth + 1, True
                elif ch == '}':
                    depth -= 1
            if started and depth <= 0:
                break
            j += 1
        if started:
            yield m.group(7), i + 1, j - i + 1


def rust_files(paths):
    if paths:
        out = []
        for p in paths:
            if os.path.isdir(p):
                for root, dirs, files in os.walk(p):
                    dirs[:] = [d for d in dirs if d not in ('target', '.git')]
                    out += [os.path.join(root, f) for f in files if f.endswith('.rs')]
            else:
                out.append(p)
        return sorted(out)
    listed = subprocess.run(['git', 'ls-files', '*.rs'], capture_output=True, text=True, check=True)
    return sorted(f for f in listed.stdout.split('\n') if f)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--file-limit', type=int, default=1000)
    ap.add_argument('--fn-limit', type=int, default=120)
    ap.add_argument('paths', nargs='*')
    args = ap.parse_args()
    over = []
    largest_file, largest_fn = (0, ''), (0, '')
    for path in rust_files(args.paths):
        with open(path, encoding='utf-8', errors='replace') as f:
            lines = f.read().split('\n')
        n = len(lines) - (1 if lines and lines[-1] == '' else 0)
        largest_file = max(largest_file, (n, path))
        if n > args.file_limit:
            over.append(f'{path}: {n} lines (limit {args.file_limit})')
        for name, start, length in functions(lines):
            largest_fn = max(largest_fn, (length, f'{path}:{start} fn {name}'))
            if length > args.fn_limit:
                over.append(f'{path}:{start}: fn {name} has {length} lines (limit {args.fn_limit})')
    print(f'largest file: {largest_file[1]} ({largest_file[0]} lines); '
          f'largest function: {largest_fn[1]} ({largest_fn[0]} lines)')
    for o in over:
        print(o)
    return 1 if over else 0


if __name__ == '__main__':
    sys.exit(main())
