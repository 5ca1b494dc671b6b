"""Every import points down the layers: common at the bottom, then devices and sim, then
render (which reads sim), then interact, which wires them all."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("common", "configs", "devices", "sim", "render", "interact")
# what each package may import of the project's own packages (besides itself)
ALLOWED = {
    "common": {"configs"},
    "configs": set(),
    "devices": {"common", "configs"},
    "sim": {"common", "configs"},
    "render": {"common", "configs", "sim"},
    "interact": {"common", "configs", "devices", "sim", "render"},
}


def imported_packages(path: Path) -> set[str]:
    """Top-level project packages named by every import in the file, function-local too."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        out.update(n.split(".")[0] for n in names if n.split(".")[0] in PACKAGES)
    return out


def test_no_import_points_up():
    upward = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for target in imported_packages(path) - {pkg} - ALLOWED[pkg]:
                upward.append(f"{path.relative_to(ROOT)} imports {target}")
    assert not upward, "\n".join(upward)


def test_the_walk_sees_local_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from interact.cli import main\n    import render.scene\n")
    assert imported_packages(f) == {"interact", "render"}
