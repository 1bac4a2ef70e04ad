"""Copy Stable-Baselines3's ``tests/`` into ``tests/sb3/`` with their imports pointed at sbx_fast.

Usage (from the repository root, with a checkout of DLR-RM/stable-baselines3)::

    python tests/sb3/vendor.py /path/to/stable-baselines3 [--commit e05d2dbe...]

Only import statements change; every other line is copied byte for byte (the script checks this and refuses to
write otherwise). The rewrite, statement by statement:

- ``from stable_baselines3[.X] import a, b as c``: ``from sbx_fast[.X] import a`` for each name sbx_fast has there
  (found by importing it now), ``c = absent("stable_baselines3[.X]", "b")`` for each name it lacks.
- ``import stable_baselines3 as sb3``: ``import sbx_fast as sb3``.
- ``import torch [as th]``, ``import torch.nn as nn``, ``import ale_py``, ``from torch.x import N``: the module
  where installed, a stand-in otherwise (``optional_module``), so that CI (no torch) still collects the file.

Run it again when sbx_fast gains names. What may not run is listed in ``exclusions.py``.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import pathlib
import subprocess
import sys

HERE = pathlib.Path(__file__).resolve().parent
OPTIONAL = ("torch", "ale_py")
SUPPORT = "from ._sb3_support import absent, optional_module  # noqa: F401 (added by vendor.py)\n"


def has_name(module: str, name: str) -> bool:
    """Whether ``from <module> import <name>`` works in sbx_fast (a name it explains as not offered does not)."""
    try:
        mod = importlib.import_module(module)
    except ImportError:
        return False
    try:
        getattr(mod, name)
        return True
    except AttributeError:
        pass
    try:
        importlib.import_module(f"{module}.{name}")
        return True
    except ImportError:
        return False


def rewrite(node: ast.Import | ast.ImportFrom) -> list[str] | None:
    """The statements replacing one import (without indentation), or None to keep it."""
    out: list[str] = []
    if isinstance(node, ast.ImportFrom):
        mod = node.module or ""
        root = mod.split(".")[0]
        if node.level or root not in ("stable_baselines3", *OPTIONAL):
            return None
        if root in OPTIONAL:
            for a in node.names:
                out.append(f"{a.asname or a.name} = optional_module({mod!r}).{a.name}")
            return out
        target = "sbx_fast" + mod[len("stable_baselines3") :]
        present = [a for a in node.names if has_name(target, a.name)]
        if present:
            names = ", ".join(a.name if a.asname is None else f"{a.name} as {a.asname}" for a in present)
            out.append(f"from {target} import {names}")
        for a in node.names:
            if a not in present:
                out.append(f"{a.asname or a.name} = absent({mod!r}, {a.name!r})")
        return out
    changed = False
    for a in node.names:
        root = a.name.split(".")[0]
        if root == "stable_baselines3":
            out.append(f"import sbx_fast{a.name[len('stable_baselines3') :]}" + (f" as {a.asname}" if a.asname else ""))
            changed = True
        elif root in OPTIONAL:
            if a.asname is None and "." in a.name:
                raise SystemExit(f"cannot rewrite 'import {a.name}' without 'as'")
            out.append(f"{a.asname or a.name} = optional_module({a.name!r})")
            changed = True
        else:
            out.append(f"import {a.name}" + (f" as {a.asname}" if a.asname else ""))
    return out if changed else None


def vendor_file(source: str) -> str:
    lines = source.splitlines(keepends=True)
    tree = ast.parse(source)
    edits = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            new = rewrite(node)
            if new is not None:
                edits.append((node, new))
    replaced: dict[int, tuple[int, list[str]]] = {}  # first line -> (last line, new lines)
    for node, new in edits:
        first, last = node.lineno - 1, node.end_lineno - 1
        line = lines[first]
        indent = line[: len(line) - len(line.lstrip())]
        if line[: node.col_offset].strip():
            raise SystemExit(f"line {node.lineno}: an import that shares its line with other code")
        tail = lines[last][node.end_col_offset :].rstrip("\n")
        if tail.strip() and not tail.strip().startswith("#"):
            raise SystemExit(f"line {node.lineno}: code after an import on the same line")
        comment = f"  {tail.strip()}" if tail.strip() else ""
        replaced[first] = (last, [f"{indent}{stmt}{comment}\n" for stmt in new])
    out: list[tuple[str, bool]] = []  # (line, whether it is a rewritten import)
    index = 0
    while index < len(lines):
        if index in replaced:
            last, new_lines = replaced[index]
            out.extend((ln, True) for ln in new_lines)
            index = last + 1
        else:
            out.append((lines[index], False))
            index += 1
    # Every line outside the rewritten imports comes through unchanged and in order (checked, not assumed).
    untouched = [ln for i, ln in enumerate(lines) if not any(f <= i <= la for f, (la, _) in replaced.items())]
    if [ln for ln, rewritten in out if not rewritten] != untouched:
        raise SystemExit("a line outside the imports changed")
    text = "".join(ln for ln, _ in out)
    return SUPPORT + text if edits else text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sb3_checkout", type=pathlib.Path)
    args = parser.parse_args()
    src = args.sb3_checkout / "tests"
    commit = subprocess.run(["git", "-C", str(args.sb3_checkout), "rev-parse", "HEAD"], capture_output=True, text=True)
    for path in sorted(src.glob("*.py")):
        out = HERE / path.name
        if path.name == "__init__.py":
            out.write_text('"""Stable-Baselines3\'s tests, vendored (see README.md here)."""\n')
            continue
        out.write_text(vendor_file(path.read_text()))
        print(f"{path.name}: written")
    (HERE / "SB3_COMMIT").write_text((commit.stdout.strip() or "unknown") + "\n")
    if (args.sb3_checkout / "LICENSE").exists():
        (HERE / "LICENSE").write_text((args.sb3_checkout / "LICENSE").read_text())


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parents[1]))
    main()
