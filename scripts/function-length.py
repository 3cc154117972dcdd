#!/usr/bin/env python3
"""No function over LIMIT lines (issue 14, item 6: TigerBeetle's limit of 70).

Usage: python3 scripts/function-length.py [--limit N] [--self-test] [ROOT]

Checks every .cpp, .h and .inc file under ROOT's core/, alloc/, env/,
models/, align/ and harness/ (default ROOT: the repository this script is
in). A function's length is counted from the line of its opening brace to
the line of its closing brace, both included; the signature before the
brace does not count, however many lines it takes.

How a function is found: comments, string and character literals (raw
strings too) and preprocessor lines are blanked, then the braces are
matched with a stack of scopes. A '{' opened at namespace or class scope is
a function body when the text since the last ';', '{' or '}' at that depth
(its head, which may span lines) holds a '(' and is not a struct, class,
union, enum, namespace or extern head nor an '= ...' initialiser. Lambdas
and local classes count as part of the function they are in. Macros that
take a body, such as PYBIND11_MODULE(maorl, m) { ... }, are functions too.

The CLI (harness/cli/) may exceed the limit only with a reason in a
comment (issue 14): a comment directly above the function that says "over
the function-length limit" (any case) and why. Nothing else may.

Exit 0 when every function is within the limit, 1 otherwise (each one over
it printed as FILE:LINE: N lines: HEAD).
"""
import os
import re
import sys
import tempfile

ROOMS = ("core", "alloc", "env", "models", "align", "harness")
EXEMPT_ROOM = "harness/cli/"
EXEMPT_MARK = "over the function-length limit"


def blank(text):
    return re.sub(r"[^\n]", " ", text)


def strip_code(src):
    """The source with comments, literals and preprocessor lines blanked
    (newlines kept, so line numbers stay)."""
    out = []
    i = 0
    n = len(src)
    while i < n:
        c = src[i]
        if src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
            out.append(blank(src[i:j]))
            i = j
            continue
        if src.startswith("/*", i):
            j = src.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(blank(src[i:j]))
            i = j
            continue
        raw = re.match(r'(?:u8|u|U|L)?R"([^(\s]{0,16})\(', src[i:i + 24])
        if raw and (i == 0 or not (src[i - 1].isalnum() or src[i - 1] == "_")):
            end = ")" + raw.group(1) + '"'
            j = src.find(end, i + raw.end())
            j = n if j < 0 else j + len(end)
            out.append(blank(src[i:j]))
            i = j
            continue
        # A quote after a digit is C++14's digit separator (1'000), not a literal.
        if c == '"' or (c == "'" and not (i > 0 and src[i - 1].isalnum())):
            j = i + 1
            while j < n and src[j] != c and src[j] != "\n":
                j += 2 if src[j] == "\\" else 1
            j = min(j + 1, n)
            out.append(c + blank(src[i + 1:j - 1]) + c)
            i = j
            continue
        out.append(c)
        i += 1
    lines = "".join(out).split("\n")
    kept = []
    continued = False
    for line in lines:
        if continued or line.lstrip().startswith("#"):
            continued = line.rstrip().endswith("\\")
            kept.append("")
        else:
            kept.append(line)
    return "\n".join(kept)


def scope_kind(head, at_file_scope):
    """'ns', 'class', 'fn' or 'other' for a '{' with this head."""
    if not at_file_scope:
        return "other"
    h = re.sub(r"\s+", " ", head).strip()
    h = re.sub(r"^template\s*<[^{;]*?>\s*", "", h)
    if re.match(r"^(inline )?namespace\b", h) or (re.match(r"^extern\b", h) and "(" not in h):
        return "ns"
    if re.match(r"^(typedef )?(struct|class|union|enum)\b", h):
        return "class"
    if "(" in h and not re.search(r"(^|[^=!<>])=([^=]|$)", h.split("(")[0]):
        return "fn"
    return "other"


def functions(src):
    """(length, first line of the head, line of '{', head) of every function."""
    text = strip_code(src)
    stack = []  # (kind, line of '{', head, first line of the head)
    head_start = 0
    line = 1
    found = []
    for i, c in enumerate(text):
        if c == "\n":
            line += 1
        if c not in ";{}":
            continue
        if c == "{":
            head = text[head_start:i]
            at_file_scope = all(kind in ("ns", "class") for kind, _, _, _ in stack)
            lead = head[:len(head) - len(head.lstrip())]
            head_line = line - head.count("\n") + lead.count("\n")
            stack.append((scope_kind(head, at_file_scope), line, re.sub(r"\s+", " ", head).strip(), head_line))
        elif c == "}" and stack:
            kind, start, head, head_line = stack.pop()
            if kind == "fn":
                found.append((line - start + 1, head_line, start, head))
        head_start = i + 1
    return found


def exempt(path, src_lines, head_line):
    """A CLI function with the reason comment directly above its head."""
    if EXEMPT_ROOM not in path.replace(os.sep, "/"):
        return False
    k = head_line - 2  # the line above the head, 0-based
    comment = []
    while k >= 0 and src_lines[k].lstrip().startswith("//"):
        comment.append(src_lines[k])
        k -= 1
    return EXEMPT_MARK in " ".join(" ".join(comment).replace("//", " ").split()).lower()


def check(paths, limit):
    over = []
    for path in paths:
        with open(path, encoding="utf-8", errors="replace") as f:
            src = f.read()
        lines = src.split("\n")
        for length, head_line, _, head in functions(src):
            if length > limit and not exempt(path, lines, head_line):
                over.append((path, head_line, length, head))
    return over


def sources(root):
    for room in ROOMS:
        for folder, _, names in os.walk(os.path.join(root, room)):
            for name in sorted(names):
                if name.endswith((".cpp", ".h", ".inc")):
                    yield os.path.join(folder, name)


def self_test():
    """The checker on made-up files: it must find what is over and only that."""
    def body(n):  # a function whose braces span n lines
        return "{\n" + "  x += 1;\n" * (n - 2) + "}\n"
    cases = [
        ("core/a.cpp", "int f(int a,\n      int b) " + body(71), 1),      # multi-line signature, 71 lines
        ("core/b.cpp", "int f() " + body(70), 0),                           # exactly the limit
        ("core/c.cpp", "namespace x {\nstruct S {\n  void g() " + body(72) + "};\n}\n", 1),  # a member function
        ("core/d.cpp", "const char* k = \"{{{\";\n// }\nint f() " + body(71), 1),  # braces in literals and comments
        ("core/e.cpp", "int t[] = {\n" + "1,\n" * 80 + "};\n", 0),         # a table is not a function
        ("core/f.cpp", "void f() {\n  auto l = [] " + body(40) + "  auto m = [] " + body(40) + "}\n", 1),  # lambdas inside
        ("harness/cli/g.cpp", "// Over the function-length limit: one flat table.\nint f() " + body(90), 0),
        ("core/h.cpp", "// Over the function-length limit: one flat table.\nint f() " + body(90), 1),  # not the CLI
        ("core/i.cpp", "PYBIND11_MODULE(m, n) " + body(75), 1),
        ("core/j.cpp", 'const char* s = R"x(\n{\n)x";\nint f() ' + body(71), 1),  # a raw string
    ]
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        for rel, src, expected in cases:
            path = os.path.join(tmp, rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w") as f:
                f.write(src)
            got = len(check([path], 70))
            if got != expected:
                failures += 1
                print(f"self-test {rel}: {got} function(s) over the limit, expected {expected}")
    print(f"self-test: {len(cases) - failures} passed, {failures} failed")
    return 1 if failures else 0


def main(argv):
    limit = 70
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    args = list(argv)
    if "--self-test" in args:
        return self_test()
    if "--limit" in args:
        k = args.index("--limit")
        limit = int(args[k + 1])
        del args[k:k + 2]
    if args:
        root = args[0]
    paths = list(sources(root))
    over = check(paths, limit)
    for path, head_line, length, head in over:
        print(f"{os.path.relpath(path, root)}:{head_line}: {length} lines: {head[:100]}")
    print(f"{len(over)} function(s) over {limit} lines in {len(paths)} files")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
