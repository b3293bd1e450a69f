#!/usr/bin/env python3
"""Offline check that what the repository's text cites exists in the repository.

Checks, over the files git knows (tracked, plus new files not ignored):

1. every relative Markdown link `[text](path)` and image `![alt](path)` in a `*.md` file resolves
   to an existing file or directory, relative to the Markdown file (`#anchor` stripped; when the
   target is a Markdown file, the anchor must name one of its headings); http(s) and mailto
   links are skipped;
2. every repository path cited in inline backticks in a `*.md` file (it contains a `/` and ends
   in one of `KNOWN_EXTENSIONS`) exists, relative to the repository root or to the Markdown file;
   placeholders and generated outputs (`SKIP_PREFIXES`, globs, `<...>`) are skipped;
3. every `docs/*.md` page cited in a Rust comment exists;
4. no file cites the team's brief that lives outside the repository (`FORBIDDEN`).

Prints every problem as `file:line: message` and exits 1 if there is any, 0 otherwise.
Standard library only; run from anywhere: `python3 .ci/check_links.py [REPO_ROOT]`.
"""

import os
import re
import subprocess
import sys
import unicodedata

KNOWN_EXTENSIONS = (".rs", ".toml", ".md", ".sh", ".py", ".json")

# Backticked paths that name outputs of a run or placeholders, not files of the repository.
SKIP_PREFIXES = (
    "out/",
    "target/",
    "DIR/",
    "OUT/",
    "OUT_DIR/",
    "/",
    "~",
    "$",
)

# Written in two parts so that this script does not cite them itself.
FORBIDDEN = ("DESIGN" + ".md", ".." + "/shared")

LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
INLINE_CODE = re.compile(r"(`+)(.+?)\1")
FENCE = re.compile(r"^\s*(```|~~~)")
RUST_DOC_CITE = re.compile(r"(?<![\w/.-])docs/[A-Za-z0-9_./-]+\.md\b")


def repo_files(root):
    """Files git knows about (tracked or new and not ignored), relative to `root`."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=root,
            check=True,
            capture_output=True,
        ).stdout
        names = [n for n in out.decode("utf-8", "replace").split("\0") if n]
        return sorted(n for n in set(names) if os.path.isfile(os.path.join(root, n)))
    except (OSError, subprocess.CalledProcessError):
        found = []
        for d, dirs, files in os.walk(root):
            dirs[:] = [x for x in dirs if x not in (".git", "target", "out")]
            for f in files:
                found.append(os.path.relpath(os.path.join(d, f), root))
        return sorted(found)


def read_lines(path):
    try:
        with open(path, encoding="utf-8") as f:
            return f.read().splitlines()
    except (UnicodeDecodeError, OSError):
        return None


def prose_lines(lines):
    """(line number, text) of the lines outside fenced code blocks."""
    fenced = False
    for no, line in enumerate(lines, 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield no, line


def slug(heading):
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"`|\*\*|__", "", heading.strip().lower())
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)
    kept = []
    for ch in text:
        cat = unicodedata.category(ch)
        if ch in " -_" or cat[0] in "LN":
            kept.append(ch)
    return "".join(kept).replace(" ", "-")


def anchors(path, cache):
    if path not in cache:
        seen = {}
        result = set()
        for _, line in prose_lines(read_lines(path) or []):
            m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
            if m:
                base = slug(m.group(1))
                n = seen.get(base, 0)
                seen[base] = n + 1
                result.add(base if n == 0 else f"{base}-{n}")
        cache[path] = result
    return cache[path]


def check_markdown(root, rel, lines, problems, anchor_cache):
    here = os.path.dirname(os.path.join(root, rel))
    for no, line in prose_lines(lines):
        for m in LINK.finditer(line):
            target = m.group(1)
            if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):
                continue  # http:, https:, mailto:, ...
            path, _, anchor = target.partition("#")
            if not path:
                full = os.path.join(root, rel)
            else:
                full = os.path.normpath(os.path.join(here, path))
                if not os.path.exists(full):
                    problems.append(f"{rel}:{no}: broken link `{target}`")
                    continue
            if anchor and full.endswith(".md") and os.path.isfile(full):
                if anchor not in anchors(full, anchor_cache):
                    problems.append(f"{rel}:{no}: no heading for anchor `{target}`")
        without_links = LINK.sub("", line)
        for m in INLINE_CODE.finditer(without_links):
            token = m.group(2).strip()
            if not cited_path(token):
                continue
            path = re.sub(r":\d+(-\d+)?$", "", token)
            if not (
                os.path.exists(os.path.join(root, path))
                or os.path.exists(os.path.normpath(os.path.join(here, path)))
            ):
                problems.append(f"{rel}:{no}: cited file `{token}` does not exist")


def cited_path(token):
    """Whether a backticked token looks like a path of the repository."""
    if any(c in token for c in " *<>{}|=,;()[]'\"") or "/" not in token:
        return False
    if token.startswith(SKIP_PREFIXES) or "://" in token:
        return False
    bare = re.sub(r":\d+(-\d+)?$", "", token)
    return bare.endswith(KNOWN_EXTENSIONS)


def check_rust(root, rel, lines, problems):
    for no, line in enumerate(lines, 1):
        _, sep, comment = line.partition("//")
        if not sep:
            continue
        for m in RUST_DOC_CITE.finditer(comment):
            if not os.path.isfile(os.path.join(root, m.group(0))):
                problems.append(f"{rel}:{no}: cited page `{m.group(0)}` does not exist")


def check_forbidden(rel, lines, problems):
    for no, line in enumerate(lines, 1):
        for word in FORBIDDEN:
            if word in line:
                problems.append(f"{rel}:{no}: cites `{word}`, which is not in the repository")


def main(argv):
    root = os.path.abspath(argv[1] if len(argv) > 1 else os.path.join(os.path.dirname(__file__), ".."))
    me = os.path.relpath(os.path.abspath(__file__), root)
    problems = []
    anchor_cache = {}
    for rel in repo_files(root):
        lines = read_lines(os.path.join(root, rel))
        if lines is None:
            continue  # binary or unreadable
        if rel != me:
            check_forbidden(rel, lines, problems)
        if rel.endswith(".md"):
            check_markdown(root, rel, lines, problems, anchor_cache)
        elif rel.endswith(".rs"):
            check_rust(root, rel, lines, problems)
    def position(problem):
        file, line, _ = problem.split(":", 2)
        return file, int(line)

    for p in sorted(problems, key=position):
        print(p)
    if problems:
        print(f"check_links: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print("check_links: every link and cited file exists")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
