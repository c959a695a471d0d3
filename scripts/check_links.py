#!/usr/bin/env python3
"""Checks every relative link of every tracked Markdown file of the repository.

    python3 scripts/check_links.py

A link is `[text](target)`, `![alt](target)` or a reference definition `[name]: target`,
outside code blocks and code spans. A target with a scheme (`https:`, `mailto:`, ...) is not
relative and is left alone. For the others, the path (relative to the linking file, or to the
repository's root when it starts with `/`) must exist, and an anchor (`file.md#anchor`, or
`#anchor` for the file itself) into a Markdown file must name one of its headings, slugged as
GitHub does: lower case, every character but letters, digits, `-`, `_` and spaces dropped,
spaces turned into `-`, a repeated slug numbered `-1`, `-2`, ...; explicit HTML `id`/`name`
anchors count too. Anchors into other files (`main.rs#L10`) are not checked.

Prints `FILE:LINE: broken link TARGET` for each broken link and exits 1 if there is any;
otherwise prints one line counting what it checked and exits 0. Python 3 standard library only.
"""

import os
import re
import subprocess
import sys
import unicodedata
from urllib.parse import unquote

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

FENCE = re.compile(r"^\s{0,3}(`{3,}|~{3,})")
ATX = re.compile(r"^\s{0,3}(#{1,6})(?:\s+(.*?))?\s*$")
SETEXT = re.compile(r"^\s{0,3}(=+|-+)\s*$")
# [text](target "title") and ![alt](target); the text may hold one level of brackets, as in
# a linked image [![alt](img.png)](page.md).
INLINE = re.compile(r"!?\[((?:[^\[\]]|\[[^\[\]]*\])*)\]\(\s*(<[^>]*>|[^\s()]+)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*\)")
REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)")
HTML_ID = re.compile(r"<[^>]*\b(?:id|name)\s*=\s*[\"']([^\"']+)[\"']", re.IGNORECASE)
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def code_spans_blanked(line):
    """The line with every code span replaced by spaces (columns kept)."""
    out, i = [], 0
    while i < len(line):
        if line[i] == "`":
            j = i
            while j < len(line) and line[j] == "`":
                j += 1
            ticks = line[i:j]
            end = line.find(ticks, j)
            if end < 0:
                out.append(line[i:j])
                i = j
                continue
            out.append(" " * (end + len(ticks) - i))
            i = end + len(ticks)
        else:
            out.append(line[i])
            i += 1
    return "".join(out)


def prose_lines(text):
    """(line number, line) of every line outside fenced code blocks, code spans blanked."""
    fence = None
    for n, line in enumerate(text.splitlines(), 1):
        m = FENCE.match(line)
        if fence:
            if m and m.group(1)[0] == fence[0] and len(m.group(1)) >= len(fence):
                fence = None
            continue
        if m:
            fence = m.group(1)
            continue
        yield n, code_spans_blanked(line)


def heading_text(raw):
    """A heading's text as GitHub renders it: links and images as their text, no markup."""
    t = re.sub(r"!?\[((?:[^\[\]]|\[[^\[\]]*\])*)\]\([^)]*\)", r"\1", raw)
    t = re.sub(r"<[^>]+>", "", t)
    return t.replace("`", "").replace("*", "")


def slug(text):
    kept = []
    for ch in text.strip().lower():
        if ch.isalnum() or ch in "-_ " or unicodedata.category(ch).startswith("M"):
            kept.append(ch)
    return "".join(kept).replace(" ", "-")


def anchors(path, cache={}):
    """The anchors of Markdown file `path`: its headings' slugs and its explicit ids."""
    if path in cache:
        return cache[path]
    with open(path, encoding="utf-8") as f:
        text = f.read()
    found, seen = set(), {}
    fence, prev = None, ""
    for line in text.splitlines():
        m = FENCE.match(line)
        if fence:
            if m and m.group(1)[0] == fence[0] and len(m.group(1)) >= len(fence):
                fence = None
            prev = ""
            continue
        if m:
            fence, prev = m.group(1), ""
            continue
        title = None
        a = ATX.match(line)
        if a:
            title = re.sub(r"\s+#+$", "", a.group(2) or "")
        elif SETEXT.match(line) and prev.strip() and not ATX.match(prev) and "|" not in prev:
            title = prev
        if title is not None:
            s = slug(heading_text(title))
            k = seen.get(s, 0)
            seen[s] = k + 1
            found.add(s if k == 0 else f"{s}-{k}")
        found.update(HTML_ID.findall(line))
        prev = "" if title is not None else line
    cache[path] = found
    return found


def targets(line):
    for m in INLINE.finditer(line):
        yield m.group(2)
    m = REFDEF.match(line)
    if m:
        yield m.group(1)


def broken(md, target):
    """Why `target`, linked from Markdown file `md` (repository-relative), is broken, or None."""
    t = target[1:-1] if target.startswith("<") and target.endswith(">") else target
    if SCHEME.match(t):
        return None
    path, _, anchor = t.partition("#")
    path, anchor = unquote(path), unquote(anchor)
    if path:
        base = ROOT if path.startswith("/") else os.path.dirname(os.path.join(ROOT, md))
        full = os.path.normpath(os.path.join(base, path.lstrip("/")))
    else:
        full = os.path.join(ROOT, md)
    if not os.path.exists(full):
        return "no such file"
    if anchor and full.endswith(".md") and os.path.isfile(full):
        if anchor not in anchors(full):
            return "no such heading"
    return None


def main():
    files = subprocess.run(
        ["git", "ls-files", "-z", "--", "*.md"], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout.split("\0")
    files = [f for f in files if f and os.path.isfile(os.path.join(ROOT, f))]
    checked, bad = 0, 0
    for md in sorted(files):
        with open(os.path.join(ROOT, md), encoding="utf-8") as f:
            text = f.read()
        for n, line in prose_lines(text):
            for target in targets(line):
                if SCHEME.match(target.strip("<>")):
                    continue
                checked += 1
                if broken(md, target):
                    bad += 1
                    print(f"{md}:{n}: broken link {target}")
    if bad:
        return 1
    print(f"check_links: {checked} relative links in {len(files)} Markdown files, none broken")
    return 0


if __name__ == "__main__":
    sys.exit(main())
