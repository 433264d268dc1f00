"""The README's library snippet runs as written."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_readme_snippet_runs():
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "README has no python block"
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)
    rec, finals = ns["rec"], ns["finals"]
    assert rec["com"].shape == (60, 3)
    assert finals.data.qpos.shape[0] == 4
    assert (finals.fail == 0).all()


def test_readme_names_the_test_command():
    assert "python -m pytest" in README.read_text()
