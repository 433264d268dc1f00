"""The package's folders are its floors: every import goes down a floor (or stays on its own), the
README's layout lists the package as it is, every study page is indexed."""

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = ROOT / "mjx_bird"

#: Floors from the bottom: a module may import its own floor's and lower floors' modules only.
#: Within floor 2 the controllers stack cosine < ga < grad (no cycles between them).
FLOORS = {
    "runtime": 0,
    "physics": 1,
    "cosine": 2.0,
    "ga": 2.1,
    "grad": 2.2,
    "presets": 2.5,
    "io": 3.0,
    "viz": 3.1,
    "runs": 3.2,
    "studies": 3.3,
    "bench": 3.4,
    "cli": 4,
}


def _modules():
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        yield ".".join(parts), path


def _imports(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            yield node.module
            yield from (f"{node.module}.{a.name}" for a in node.names)


def _floor(name: str):
    parts = name.split(".")
    return FLOORS.get(parts[1]) if len(parts) > 1 else None


def test_no_import_goes_up_a_floor():
    up = []
    for name, path in _modules():
        mine = _floor(name)
        if mine is None:
            continue
        for dep in _imports(path):
            theirs = _floor(dep) if dep.startswith("mjx_bird.") else None
            if theirs is not None and theirs > mine:
                up.append(f"{name} -> {dep}")
    assert not up, up


def test_every_floor_is_in_the_table_and_names_itself():
    tops = {p.stem for p in PKG.iterdir() if p.suffix == ".py" and p.stem != "__init__"}
    tops |= {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert tops == set(FLOORS), tops ^ set(FLOORS)
    for name in FLOORS:
        init = PKG / name / "__init__.py" if (PKG / name).is_dir() else PKG / f"{name}.py"
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and len(doc.split()) >= 10, f"{init} says nothing about its floor"


def test_readme_layout_lists_the_package():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Layout", 1)[1].split("```")[1]
    listed = {
        line.split()[0].rstrip("/").removesuffix(".py") for line in block.strip().splitlines()
    }
    assert listed == set(FLOORS), listed ^ set(FLOORS)


def test_every_study_has_a_page_in_the_index():
    results = ROOT / "docs" / "results"
    index = (results / "README.md").read_text()
    for study in (p for p in results.iterdir() if p.is_dir()):
        assert (study / "README.md").exists(), study
        assert f"]({study.name}/README.md)" in index, study.name


def test_experiments_are_thin():
    for path in (ROOT / "experiments").glob("*.py"):
        text = path.read_text()
        assert "sys.path" not in text, path
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mjx_bird"):
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private, (path, private)
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                base = node.value
                if isinstance(base, ast.Name) and base.id not in ("self", "cls", "os", "sys"):
                    raise AssertionError(
                        f"{path}:{node.lineno} uses the private {base.id}.{node.attr}"
                    )


def test_package_imports_no_private_name_across_modules():
    """Neither ``from mjx_bird.x import _y`` nor ``x._y`` on a name imported from the package."""
    bad = []
    for name, path in _modules():
        tree = ast.parse(path.read_text())
        imported = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mjx_bird"):
                bad += [
                    f"{name}: {node.module}.{a.name}"
                    for a in node.names
                    if re.match(r"_[a-zA-Z]", a.name)
                ]
                imported |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.Import):
                imported |= {
                    a.asname or a.name.split(".")[0]
                    for a in node.names
                    if a.name.startswith("mjx_bird")
                }
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and re.match(r"_[a-zA-Z]", node.attr)
                and isinstance(node.value, ast.Name)
                and node.value.id in imported
            ):
                bad.append(f"{name}:{node.lineno} {node.value.id}.{node.attr}")
    assert not bad, bad
