"""The Python examples of docs/python.md run as written: every ```python block, in order, in one
namespace, from a folder that has the repository's cases/ (as a session started in a clone)."""
import re

import matplotlib

matplotlib.use("Agg")

from conftest import REPO

BLOCK = re.compile(r"^```python\n(.*?)^```", re.MULTILINE | re.DOTALL)


def code_blocks(path):
    return BLOCK.findall(path.read_text())


def test_python_guide_examples_run(tmp_path, monkeypatch, capsys):
    blocks = code_blocks(REPO / "docs" / "python.md")
    assert len(blocks) >= 6
    (tmp_path / "cases").symlink_to(REPO / "cases")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "docs_python"}
    for number, code in enumerate(blocks, start=1):
        exec(compile(code, f"docs/python.md block {number}", "exec"), namespace)
    printed = capsys.readouterr().out
    assert "completed" in printed and "refused:" in printed
    assert (tmp_path / "tube.png").stat().st_size > 10_000
    # the block built from nothing falls freely: its mean speed is -g t to within 5 %
    assert abs(namespace["vy"].mean() / (-9.81 * 0.002) - 1.0) < 0.05


def test_readme_python_example_runs(tmp_path, monkeypatch):
    blocks = code_blocks(REPO / "README.md")
    assert len(blocks) == 1 and len(blocks[0].splitlines()) <= 12
    (tmp_path / "cases").symlink_to(REPO / "cases")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "readme"}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    assert namespace["results"].status == "completed" and (tmp_path / "sod.png").exists()
