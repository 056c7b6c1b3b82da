#!/usr/bin/env python3
"""The module graph of Sylva, drawn from the code.

Scans src/**/*.rs for references from one top-level module (src/<module>/ or
src/<module>.rs) to another: `use crate::X`, `crate::X::...` and grouped
`use crate::{X, Y::...}` in the library, `sylva::X` and `cli::` in the
binary (src/main.rs and src/cli/, drawn as the `cli` node). Comments are
skipped, so a doc link is not a dependency.

The modules are ranked in layers, top to bottom (LAYERS below). A module may
use modules in layers below its own; an edge to its own layer or one above
it is an *upward edge*, and every upward edge is printed in a list of its
own. With --check the script exits with status 1 when there is one.

    python3 tools/module_graph.py            # Mermaid graph, edge list, upward edges
    python3 tools/module_graph.py --dot      # Graphviz dot instead of Mermaid
    python3 tools/module_graph.py --check    # the same, status 1 on an upward edge

Python 3 standard library only; run it from anywhere inside the repository.
"""

import argparse
import pathlib
import re
import sys

# Top to bottom. The command sits on top; `bench` (the sweep and the ray
# replay) is a tool built on the whole library, and `export` (the built
# scene to other renderers' formats) beside it; `scene` reads the file and
# drives every stage; then the stages, each above the ones it consumes:
# the integrators use the acceleration structure, level-of-detail chains
# re-tessellate L-system strings, the plant generators mesh at the
# tessellator's detail, and everything uses geometry. `output`
# (files and images) and `sys` (process facts: memory, RSS, CPU time) are
# the base.
# `texgen` (textures Sylva draws) needs only output's sRGB curve, so the
# scene, the renderer (terrain rules' noise) and the command use it.
LAYERS = [
    ["cli"],
    ["bench", "export", "farm"],
    ["scene"],
    ["ecosystem"],
    ["render"],
    ["lod"],
    ["plants"],
    ["lsystem"],
    ["accel"],
    ["geometry"],
    ["texgen"],
    ["output"],
    ["sys", "input"],
]

RANK = {m: i for i, layer in enumerate(LAYERS) for m in layer}

USE_GROUP = re.compile(r"\buse\s+crate::\{")
CRATE_PATH = re.compile(r"(?<![\w$])crate::([a-z_][a-z0-9_]*)")
SYLVA_PATH = re.compile(r"(?<![\w$])sylva::([a-z_][a-z0-9_]*)")
CLI_PATH = re.compile(r"(?<![\w$:])cli::")


def repo_root():
    here = pathlib.Path(__file__).resolve().parent
    for p in [here, *here.parents]:
        if (p / "Cargo.toml").is_file() and (p / "src").is_dir():
            return p
    sys.exit("module_graph.py: no Cargo.toml with a src/ above " + str(here))


def module_of(src, path):
    """The top-level module a file belongs to (main.rs and cli/ are `cli`)."""
    rel = path.relative_to(src)
    first = rel.parts[0]
    if first in ("main.rs", "cli"):
        return "cli"
    if first == "lib.rs":
        return None
    return first[:-3] if first.endswith(".rs") else first


def code_lines(text):
    """The lines of a Rust file without comments and string literals."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    for line in text.splitlines():
        line = re.sub(r'"(?:\\.|[^"\\])*"', '""', line)
        cut = line.find("//")
        yield line if cut < 0 else line[:cut]


def grouped_heads(body):
    """Top-level names in the body of `use crate::{...}`."""
    heads, depth, token = [], 0, ""
    for ch in body + ",":
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        elif ch == "," and depth == 0:
            name = re.match(r"\s*([a-z_][a-z0-9_]*)", token)
            if name:
                heads.append(name.group(1))
            token = ""
            continue
        if depth == 0:
            token += ch
    return heads


def references(src, path):
    """(target module, line number) pairs of one file."""
    binary = module_of(src, path) == "cli"
    lines = list(code_lines(path.read_text(encoding="utf-8")))
    refs = []
    i = 0
    while i < len(lines):
        line = lines[i]
        group = USE_GROUP.search(line)
        if group:
            # A grouped import may span lines: read on to its closing brace.
            rest, depth, j, body = line[group.end():], 1, i, ""
            while True:
                for ch in rest:
                    depth += (ch == "{") - (ch == "}")
                    if depth == 0:
                        break
                    body += ch
                if depth == 0 or j + 1 >= len(lines):
                    break
                j += 1
                rest = lines[j]
            refs.extend((head, i + 1) for head in grouped_heads(body))
            i = j + 1
            continue
        for m in CRATE_PATH.finditer(line):
            refs.append((m.group(1), i + 1))
        if binary:
            for m in SYLVA_PATH.finditer(line):
                refs.append((m.group(1), i + 1))
        i += 1
    return refs


def scan(root):
    src = root / "src"
    modules = set()
    for p in src.iterdir():
        if p.is_dir():
            modules.add(p.name)
        elif p.suffix == ".rs" and p.name not in ("lib.rs", "main.rs"):
            modules.add(p.stem)
    modules.add("cli")
    edges = {}  # (from, to) -> [(file, line)]
    for path in sorted(src.rglob("*.rs")):
        frm = module_of(src, path)
        if frm is None:
            continue
        for to, line in references(src, path):
            if to == frm or to not in modules:
                continue  # self, or `crate::SomeItem` at the crate root
            edges.setdefault((frm, to), []).append((path.relative_to(root), line))
    return modules, edges


def is_upward(frm, to):
    return RANK[to] <= RANK[frm]


def mermaid(modules, edges, up):
    out = ["```mermaid", "flowchart TD"]
    for layer in LAYERS:
        out.extend(f"    {m}" for m in layer if m in modules)
    upward_ids = []
    for n, (frm, to) in enumerate(sorted(edges, key=order_key)):
        if (frm, to) in up:
            out.append(f"    {frm} -. up .-> {to}")
            upward_ids.append(n)
        else:
            out.append(f"    {frm} --> {to}")
    for n in upward_ids:
        out.append(f"    linkStyle {n} stroke:#d00,stroke-width:2px")
    out.append("```")
    return out


def dot(modules, edges, up):
    out = ["digraph sylva {", "    rankdir=TB; node [shape=box];"]
    for layer in LAYERS:
        present = [m for m in layer if m in modules]
        if present:
            out.append("    { rank=same; " + " ".join(present) + "; }")
    for frm, to in sorted(edges, key=order_key):
        style = ' [color=red, style=dashed, label="up"]' if (frm, to) in up else ""
        out.append(f"    {frm} -> {to}{style};")
    out.append("}")
    return out


def order_key(edge):
    return (RANK[edge[0]], RANK[edge[1]], edge)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dot", action="store_true", help="Graphviz dot instead of Mermaid")
    ap.add_argument("--check", action="store_true", help="exit with status 1 on an upward edge")
    args = ap.parse_args()

    root = repo_root()
    modules, edges = scan(root)
    unplaced = sorted(m for m in modules if m not in RANK)
    if unplaced:
        print("modules with no layer (add them to LAYERS in tools/module_graph.py): "
              + ", ".join(unplaced))
        return 1
    up = {e for e in edges if is_upward(*e)}

    print("\n".join(dot(modules, edges, up) if args.dot else mermaid(modules, edges, up)))
    print()
    print("Edges (from -> to: references):")
    for frm, to in sorted(edges, key=order_key):
        mark = "  UP" if (frm, to) in up else ""
        print(f"  {frm} -> {to}: {len(edges[(frm, to)])}{mark}")
    print()
    print(f"UPWARD EDGES ({len(up)}):")
    if not up:
        print("  none")
    for frm, to in sorted(up, key=order_key):
        where = ", ".join(f"{f}:{n}" for f, n in edges[(frm, to)])
        print(f"  {frm} -> {to}  ({where})")
    cycles = sorted((a, b) for a, b in edges if (b, a) in edges and RANK[a] < RANK[b])
    if cycles:
        print()
        print("Modules that use each other (each pair's upward half is listed above):")
        for a, b in cycles:
            there = ", ".join(f"{f}:{n}" for f, n in edges[(a, b)])
            print(f"  {a} <-> {b}  ({a} -> {b}: {there})")
    return 1 if (args.check and up) else 0


if __name__ == "__main__":
    sys.exit(main())
