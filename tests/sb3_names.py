"""Stable-Baselines3's public names, module by module, recorded as data (tests/data/sb3_public_names.json) so that
tests/test_sb3_paths.py checks sbx_fast's SB3 paths without SB3 installed.

    python tests/sb3_names.py --record   # needs SB3 (the bench extra): rewrite the data from the installed SB3
    python tests/sb3_names.py            # print the installed SB3's names, record nothing

The modules: ``stable_baselines3`` itself and every module of ``stable_baselines3.common`` and
``stable_baselines3.her`` (the algorithm packages, ``stable_baselines3.sac`` and so on, are not recorded: sbx_fast
offers the algorithms at its top level).

A module's public names: what its source defines at top level (``def``, ``class``, assignments, also inside a
top-level ``with``) without a leading underscore, plus what its ``__all__`` lists, plus ``__version__``. Names a
module only imports (``numpy as np``, ``torch as th``, ``gymnasium``, ``typing``, other SB3 modules) do not count
unless ``__all__`` lists them. The sources are parsed, never imported, so recording needs neither torch nor SB3's
optional extras.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import json
import pathlib
from typing import Any

DATA_FILE = pathlib.Path(__file__).resolve().parent / "data" / "sb3_public_names.json"
PACKAGES = ("stable_baselines3.common", "stable_baselines3.her")
RULE = (
    "names defined at a module's top level (def, class, assignment; also inside a top-level with) without a leading "
    "underscore, "
    "plus its __all__, plus __version__; imported names only when __all__ lists them"
)


def sb3_root() -> pathlib.Path:
    """The folder of the installed ``stable_baselines3`` package (found without importing it)."""
    spec = importlib.util.find_spec("stable_baselines3")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("stable_baselines3 is not installed (pip install -e '.[bench]')")
    return pathlib.Path(next(iter(spec.submodule_search_locations)))


def module_files(root: pathlib.Path) -> dict[str, pathlib.Path]:
    """Module name -> source file, for ``stable_baselines3`` and every module of :data:`PACKAGES`."""
    files = {"stable_baselines3": root / "__init__.py"}
    for package in PACKAGES:
        folder = root.joinpath(*package.split(".")[1:])
        for path in sorted(folder.rglob("*.py")):
            parts = ["stable_baselines3", *path.relative_to(root).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            files[".".join(parts)] = path
    return dict(sorted(files.items()))


def public_names(source: str) -> list[str]:
    """The public names of a module's source (see the module docstring for the rule)."""
    defined: set[str] = set()
    exported: set[str] = set()
    statements = list(ast.parse(source).body)
    while statements:
        node = statements.pop()
        if isinstance(node, ast.With):  # runs unconditionally (SB3 sets __version__ in one); if and try do not
            statements.extend(node.body)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                defined.update(name.id for name in ast.walk(target) if isinstance(name, ast.Name))
                if isinstance(target, ast.Name) and target.id == "__all__" and node.value is not None:
                    exported.update(ast.literal_eval(node.value))
    return sorted({name for name in defined if not name.startswith("_") or name == "__version__"} | exported)


def installed_names() -> dict[str, Any]:
    """The data :func:`load_recorded` returns, read from the installed SB3."""
    root = sb3_root()
    return {
        "stable_baselines3_version": (root / "version.txt").read_text().strip(),
        "rule": RULE,
        "modules": {name: public_names(path.read_text()) for name, path in module_files(root).items()},
    }


def load_recorded() -> dict[str, Any]:
    """The recorded data: ``stable_baselines3_version``, ``rule`` and ``modules`` (module name -> public names)."""
    return json.loads(DATA_FILE.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--record", action="store_true", help=f"write {DATA_FILE.name}")
    args = parser.parse_args()
    data = installed_names()
    text = json.dumps(data, indent=1) + "\n"
    if args.record:
        DATA_FILE.parent.mkdir(exist_ok=True)
        DATA_FILE.write_text(text)
        n_names = sum(map(len, data["modules"].values()))
        print(f"{DATA_FILE}: {len(data['modules'])} modules, {n_names} names (SB3 {data['stable_baselines3_version']})")
    else:
        print(text, end="")


if __name__ == "__main__":
    main()
