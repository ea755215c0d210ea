"""The structure checks of issue 28, read from the code's own imports:

- the file-level import graph of core/src and app/src (test modules and tests.rs files
  left out) has no circle, except at most one pair of sibling files;
- nothing under core/src other than pipeline/ imports crate::pipeline;
- no source file is over 1,000 lines outside its tests;
- the core's top-level modules import only from their own layer and the layers below
  (LAYERS, the list ARCHITECTURE.md gives), but for the exceptions it names;
- ARCHITECTURE.md names every folder and top-level file of core/src and app/src.

A file imports another when it names a path (`crate::a::b`, `super::c`, `self::d`, in a
`use` or inline) that resolves to that file's module. Prints what it finds; exits 1 when
a check fails.

    python3 scripts/structure_check.py            # from the repository root
"""
import os
import re
import sys

ROOTS = {"core": "core/src", "app": "app/src"}
MAX_LINES = 1000
# The core's layers from the bottom up (ARCHITECTURE.md, "Layers").
LAYERS = [
    ["progress", "report", "stats", "text", "camera", "lsq"],
    ["geometry", "bundle", "bal", "rig"],
    ["imgproc", "frames", "video", "events", "tracks", "sync", "audio"],
    ["track", "calib", "dynamics", "evaluate", "synth"],
    ["pipeline"],
]
# Imports of a higher layer that ARCHITECTURE.md names: (from module, to module).
LAYER_EXCEPTIONS = {("imgproc", "dynamics"), ("tracks", "track")}
PATH = re.compile(r"\b(crate|super|self)((?:::[A-Za-z_][A-Za-z0-9_]*)+)")


def strip_tests(text):
    """The text without `#[cfg(test)] mod … { … }` blocks, and whether one was found."""
    out, i = [], 0
    pattern = re.compile(r"#\[cfg\(test\)\]\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+\w+\s*\{")
    while True:
        m = pattern.search(text, i)
        if not m:
            out.append(text[i:])
            return "".join(out)
        out.append(text[i:m.start()])
        depth, j = 1, m.end()
        while j < len(text) and depth:
            depth += {"{": 1, "}": -1}.get(text[j], 0)
            j += 1
        i = j


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r"//[^\n]*", "", text)


def expand_uses(text):
    """Every path a `use` names, its brace groups expanded."""
    paths = []
    for m in re.finditer(r"\buse\s+([^;]+);", text):
        paths.extend(expand(m.group(1).replace("\n", " ").strip()))
    return paths


def expand(tree):
    tree = tree.strip()
    depth, k = 0, None
    for i, c in enumerate(tree):
        if c == "{":
            if depth == 0:
                k = i
            depth += 1
        elif c == "}":
            depth -= 1
    if k is None:
        return [re.sub(r"\s+as\s+\w+$", "", tree)]
    prefix, inner = tree[:k], tree[k + 1:tree.rindex("}")]
    parts, depth, start = [], 0, 0
    for i, c in enumerate(inner):
        if c == "{":
            depth += 1
        elif c == "}":
            depth -= 1
        elif c == "," and depth == 0:
            parts.append(inner[start:i])
            start = i + 1
    parts.append(inner[start:])
    out = []
    for p in parts:
        p = p.strip()
        if not p:
            continue
        if p == "self":
            out.append(prefix.rstrip(":"))
        else:
            out.extend(prefix + q for q in expand(p))
    return out


def module_of(root, path):
    """A file's module path (list of names) within its crate."""
    rel = os.path.relpath(path, root)[:-3].split(os.sep)
    if rel[-1] in ("mod", "lib", "main"):
        rel = rel[:-1]
    return rel


def main():
    files = {}  # (crate, module tuple) -> path
    texts = {}
    for crate, root in ROOTS.items():
        for d, _, names in os.walk(root):
            for n in names:
                if not n.endswith(".rs") or n == "tests.rs":
                    continue
                p = os.path.join(d, n)
                if p.endswith("main.rs") and crate == "app":
                    continue
                files[(crate, tuple(module_of(root, p)))] = p
                texts[p] = (crate, tuple(module_of(root, p)))
    modules = {k: v for k, v in files.items()}
    edges = {p: set() for p in texts}
    failures = set()
    long_files = []
    for p, (crate, mod) in texts.items():
        raw = open(p, encoding="utf-8").read()
        code = strip_comments(strip_tests(raw))
        lines = code.count("\n") + 1
        if lines > MAX_LINES:
            long_files.append((lines, p))
        is_mod_file = os.path.basename(p) in ("mod.rs", "lib.rs")
        here = list(mod)
        candidates = expand_uses(code) + ["".join(m.groups()) for m in PATH.finditer(code)]
        for c in candidates:
            parts = [x for x in c.split("::") if x]
            if not parts or parts[0] not in ("crate", "super", "self"):
                continue
            if parts[0] == "crate":
                base, rest = [], parts[1:]
            else:
                # A mod.rs is its folder's module: `super` is the folder's parent.
                base = here[:] if is_mod_file else here[:-1]
                rest = parts[1:]
                if parts[0] == "self":
                    base = here[:]
                while rest and rest[0] == "super":
                    base, rest = base[:-1], rest[1:]
            full = base + rest
            for n in range(len(full), -1, -1):
                target = modules.get((crate, tuple(full[:n])))
                if target:
                    if target != p:
                        edges[p].add(target)
                    break
            if crate == "core" and full[:1] == ["pipeline"] and mod[:1] != ("pipeline",):
                failures.add(f"{p} imports crate::pipeline ({c.split('::')[2] if c.count('::') > 1 else c})")
    # Strongly connected components (Tarjan).
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    sibling_pairs = [c for c in sccs if len(c) == 2 and os.path.dirname(c[0]) == os.path.dirname(c[1])]
    allowed = sibling_pairs[:1]
    for c in sccs:
        kind = "allowed sibling pair" if c in allowed else "circle"
        print(f"{kind} of {len(c)} files: {', '.join(c)}")
    print(f"{len(texts)} files, {sum(len(e) for e in edges.values())} imports between them, "
          f"{len(sccs)} circles ({sum(len(c) for c in sccs)} files)")
    layer_of = {m: k for k, ms in enumerate(LAYERS) for m in ms}
    for a, targets in sorted(edges.items()):
        if not a.startswith("core/"):
            continue
        ma = texts[a][1][:1]
        for b in sorted(targets):
            mb = texts[b][1][:1]
            if not ma or not mb or ma == mb:
                continue
            la, lb = layer_of.get(ma[0]), layer_of.get(mb[0])
            if la is None or lb is None:
                failures.add(f"{a}: module {ma[0] if la is None else mb[0]} is in no layer of LAYERS")
            elif lb > la and (ma[0], mb[0]) not in LAYER_EXCEPTIONS:
                failures.add(f"{a} imports {b}: layer {lb + 1} from layer {la + 1}")
    architecture = open("ARCHITECTURE.md", encoding="utf-8").read()
    for root in ROOTS.values():
        for name in sorted(os.listdir(root)):
            full = os.path.join(root, name)
            entry = full + "/" if os.path.isdir(full) else full
            if f"`{entry}`" not in architecture:
                failures.add(f"ARCHITECTURE.md does not name `{entry}`")
    for lines, p in sorted(long_files, reverse=True):
        print(f"over {MAX_LINES} lines outside its tests: {p} ({lines})")
    for f in sorted(failures):
        print(f)
    bad = [c for c in sccs if c not in allowed]
    if bad or failures or long_files:
        sys.exit(1)


if __name__ == "__main__":
    main()
