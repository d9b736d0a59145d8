#!/usr/bin/env python3
"""The shape of src/, measured: what issue 24's restructure set as limits.

    scripts/structure.py           prints the counts (and what each names)
    scripts/structure.py --check   also exits 1 when a count is past its limit (CI)

Counts, over the Rust files under src/ (a file's `#[cfg(test)] mod tests { ... }` block is a
test, not product code, and is left out of the line and function counts):
  - files loose in src/ (limit 6)
  - `Result<_, String>` (limit 0)
  - `#[allow(dead_code)]` (limit 0)
  - files over 600 lines, tests left out (limit 0)
  - functions over 80 lines (limit 0)
  - two-file import circles: a imports from b and b from a, neither being the other's parent
    module (limit 0)
  - blocks of 8 code lines that stand identically in two places (reported, no limit: read
    them; `use` lines, comments, blank lines and lone punctuation are passed over)
Standard library only.
"""
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
SRC = os.path.join(ROOT, "src")


def rust_files():
    for d, _, names in os.walk(SRC):
        for n in sorted(names):
            if n.endswith(".rs"):
                yield os.path.relpath(os.path.join(d, n), ROOT)


def read(path):
    with open(os.path.join(ROOT, path), encoding="utf-8") as f:
        return f.read()


def strip_comments_and_strings(text):
    """The text with comments and string/char literals blanked (newlines kept), so that
    braces and words inside them do not count."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c == "r" and re.match(r'r#*"', text[i:i + 10]) and not (i and (text[i - 1].isalnum() or text[i - 1] == "_")):
            hashes = re.match(r'r(#*)"', text[i:]).group(1)
            end = text.find('"' + hashes, i + 2 + len(hashes))
            end = n if end < 0 else end + 1 + len(hashes)
            out.append(re.sub(r"[^\n]", " ", text[i:end]))
            i = end
        elif c == '"' or (c == "b" and text.startswith('b"', i)):
            j = i + (2 if c == "b" else 1)
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append('"' + re.sub(r"[^\n]", " ", text[i + 1:j]) + '"')
            i = j + 1
        elif c == "'":
            m = re.match(r"'(\\.[^']*|[^\\'])'", text[i:i + 12])
            if m:
                out.append(" " * len(m.group(0)))
                i += len(m.group(0))
            else:  # a lifetime
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def matching_brace(code, open_at):
    depth = 0
    for j in range(open_at, len(code)):
        if code[j] == "{":
            depth += 1
        elif code[j] == "}":
            depth -= 1
            if depth == 0:
                return j
    return len(code) - 1


def test_spans(code):
    """Character spans of `#[cfg(test)] mod NAME { ... }` blocks."""
    spans = []
    for m in re.finditer(r"#\[cfg\(test\)\]\s*(pub(\([^)]*\))?\s+)?mod\s+\w+\s*\{", code):
        start = m.start()
        spans.append((start, matching_brace(code, m.end() - 1)))
    return spans


def in_spans(pos, spans):
    return any(a <= pos <= b for a, b in spans)


def product_lines(code, spans):
    lines = code.count("\n") + 1
    for a, b in spans:
        lines -= code.count("\n", a, b + 1) + 1
    return lines


def long_functions(path, code, spans, limit):
    found = []
    for m in re.finditer(r"\bfn\s+(\w+)\s*(<[^{;]*?>)?\s*\(", code):
        if in_spans(m.start(), spans):
            continue
        # The body: the first `{` after the signature that is not inside parentheses or a
        # generic list; a `;` first means a declaration without a body.
        depth, j = 0, m.end() - 1
        while j < len(code):
            ch = code[j]
            if ch in "([":
                depth += 1
            elif ch in ")]":
                depth -= 1
            elif ch == ";" and depth == 0:
                j = -1
                break
            elif ch == "{" and depth == 0:
                break
            j += 1
        if j < 0 or j >= len(code):
            continue
        end = matching_brace(code, j)
        first = code.count("\n", 0, m.start()) + 1
        last = code.count("\n", 0, end) + 1
        if last - first + 1 > limit:
            found.append(f"{path}:{first} {m.group(1)} ({last - first + 1} lines)")
    return found


def count_string_results(code):
    """`Result<T, String>` with any T, across lines."""
    n = 0
    for m in re.finditer(r"\bResult\s*<", code):
        depth, j = 1, m.end()
        top_comma = None
        while j < len(code) and depth:
            ch = code[j]
            if ch == "<":
                depth += 1
            elif ch == ">" and code[j - 1] != "-":
                depth -= 1
            elif ch == "(":
                depth += 1
            elif ch == ")":
                depth -= 1
            elif ch == "," and depth == 1:
                top_comma = j
            j += 1
        if top_comma is not None and code[top_comma + 1:j - 1].strip() == "String":
            n += 1
    return n


def module_of(path):
    """src/a/b.rs -> ('a','b'); src/a/mod.rs -> ('a',); src/lib.rs -> ()."""
    parts = path[len("src/"):-len(".rs")].split("/")
    if parts[-1] in ("mod", "lib", "main"):
        parts = parts[:-1]
    return tuple(parts)


def expand_use(tree):
    """Expands `a::{b, c::{d, e}}` into paths, each a tuple of segments."""
    tree = re.sub(r"\s+", " ", tree)
    out = []

    def walk(prefix, s):
        depth, start, items = 0, 0, []
        for i, ch in enumerate(s):
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            elif ch == "," and depth == 0:
                items.append(s[start:i])
                start = i + 1
        items.append(s[start:])
        for it in items:
            it = it.strip()
            if not it:
                continue
            if "{" in it:
                head, rest = it.split("{", 1)
                walk(prefix + [x.strip() for x in head.split("::") if x.strip()], rest.strip()[:-1])
            else:
                seg = re.split(r" as ", it)[0]
                out.append(tuple(prefix + [x.strip() for x in seg.split("::") if x.strip()]))

    walk([], tree)
    return out


def import_edges(files, codes):
    modules = {module_of(p): p for p in files}
    edges = {}
    for p in files:
        code = codes[p]
        here = module_of(p)
        is_dir_mod = p.endswith("/mod.rs") or p in ("src/lib.rs", "src/main.rs")
        base_self = here if is_dir_mod else here[:-1] + here[-1:]
        paths = []
        for m in re.finditer(r"\buse\s+([^;]+);", code):
            paths.extend(expand_use(m.group(1)))
        for m in re.finditer(r"\b((?:crate|super|self)(?:::\w+)+)", code):
            paths.append(tuple(m.group(1).split("::")))
        targets = set()
        for path in paths:
            if not path:
                continue
            if path[0] == "crate":
                absolute = list(path[1:])
            elif path[0] in ("super", "self"):
                cur = list(base_self)
                rest = list(path)
                while rest and rest[0] in ("super", "self"):
                    if rest[0] == "super":
                        cur = cur[:-1]
                    rest = rest[1:]
                absolute = cur + rest
            else:
                continue
            for k in range(len(absolute), 0, -1):
                target = modules.get(tuple(absolute[:k]))
                if target:
                    if target != p:
                        targets.add(target)
                    break
        edges[p] = targets
    return edges


def parent_of(a, b):
    ma, mb = module_of(a), module_of(b)
    return len(ma) + 1 == len(mb) and mb[:-1] == ma


def circles(files, codes):
    edges = import_edges(files, codes)
    found = []
    for a in files:
        for b in edges[a]:
            if a < b and a in edges.get(b, ()) and not parent_of(a, b) and not parent_of(b, a):
                found.append(f"{a} <-> {b}")
    return found


def code_lines(text):
    keep = []
    for no, line in enumerate(text.split("\n"), 1):
        s = line.strip()
        if not s or s.startswith("use ") or s.startswith("pub use ") or re.fullmatch(r"[{}()\[\];,.]*", s):
            continue
        keep.append((no, re.sub(r"\s+", " ", s)))
    return keep


def repeated_blocks(files, codes, size=8):
    seen = {}
    found = []
    for p in files:
        lines = code_lines(codes[p])
        last_hit = -size
        for i in range(len(lines) - size + 1):
            key = "\n".join(l for _, l in lines[i:i + size])
            first = seen.get(key)
            if first is None:
                seen[key] = (p, i, lines[i][0])
            elif not (first[0] == p and i - first[1] < size):
                if i - last_hit >= size:
                    found.append(f"{p}:{lines[i][0]} ~ {first[0]}:{first[2]}")
                last_hit = i

    return found


def main():
    check = "--check" in sys.argv
    files = list(rust_files())
    raw = {p: read(p) for p in files}
    codes = {p: strip_comments_and_strings(raw[p]) for p in files}
    loose = sorted(n for n in os.listdir(SRC) if os.path.isfile(os.path.join(SRC, n)))
    string_results = {p: count_string_results(codes[p]) for p in files}
    dead = {p: len(re.findall(r"#\[allow\([^\]]*dead_code", codes[p])) for p in files}
    big, long_fns = [], []
    for p in files:
        spans = test_spans(codes[p])
        n = product_lines(codes[p], spans)
        if n > 600:
            big.append(f"{p} ({n} lines)")
        long_fns.extend(long_functions(p, codes[p], spans, 80))
    circ = circles(files, codes)
    rep = repeated_blocks(files, codes)
    rows = [
        ("files loose in src/", len(loose), 6, loose),
        ("Result<_, String>", sum(string_results.values()), 0,
         [f"{p}: {n}" for p, n in string_results.items() if n]),
        ("#[allow(dead_code)]", sum(dead.values()), 0, [f"{p}: {n}" for p, n in dead.items() if n]),
        ("files over 600 lines (tests left out)", len(big), 0, big),
        ("functions over 80 lines", len(long_fns), 0, long_fns),
        ("two-file import circles", len(circ), 0, circ),
        ("8-line blocks standing in two places", len(rep), None, rep),
    ]
    failed = False
    for what, n, limit, items in rows:
        mark = "" if limit is None else (" ok" if n <= limit else f" OVER (limit {limit})")
        failed |= limit is not None and n > limit
        print(f"{what}: {n}{mark}")
        for it in items[:40]:
            print(f"    {it}")
        if len(items) > 40:
            print(f"    ... and {len(items) - 40} more")
    if check and failed:
        print("structure: a count is past its limit", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
