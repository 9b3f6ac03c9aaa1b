"""The documentation's code blocks that show output are run and compared.

In docs/*.md a ```text block shows output, and is checked, when it follows a ```python block (the
block is run) or a line ``<!-- output of: COMMAND -->`` (the command is run; ``{fmus}`` is the
folder of the built FMUs). A text block that is neither fails the test: no output in the docs is
left unchecked. The README's one output block is the main job's (tests/test_readme.py).
"""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ALBEDO_DATA

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
BLOCK = re.compile(r"(?:<!-- output of: (?P<command>.+?) -->\n)?```(?P<lang>\w*)\n(?P<body>.*?)```",
                   re.S)


def _outputs():
    """(page, index, source, expected) for every text block; source is ("python", code),
    ("command", text) or (None, None)."""
    out = []
    for page in DOCS:
        previous = None
        for i, m in enumerate(BLOCK.finditer(page.read_text())):
            if m["lang"] == "text":
                if m["command"]:
                    source = ("command", m["command"])
                elif previous is not None and previous["lang"] == "python" and \
                        page.read_text()[previous.end():m.start()].strip() == "":
                    source = ("python", previous["body"])
                else:
                    source = (None, None)
                out.append((page.name, i, source, m["body"]))
            previous = m
    return out


CASES = _outputs()


def test_the_docs_have_checked_output_blocks():
    assert len(CASES) >= 3, CASES


@pytest.mark.parametrize("page, index, source, expected", CASES,
                         ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_an_output_block_is_what_the_code_prints(page, index, source, expected, fmu_dir,
                                                 tmp_path):
    kind, text = source
    assert kind is not None, f"{page}: text block {index} shows output that nothing checks"
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "fmus").symlink_to(fmu_dir)
    env = dict(os.environ, ALBEDO_COSIM_DATA=str(ALBEDO_DATA), PYTHONPATH=str(ROOT))
    if kind == "python":
        command = [sys.executable, "-c", text]
        cwd = tmp_path
    else:
        command = [sys.executable if word == "python" else word
                   for word in shlex.split(text.replace("{fmus}", str(fmu_dir)))]
        cwd = ROOT
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == expected.strip(), done.stdout


def test_no_page_refers_outside_the_repository():
    for page in [ROOT / "README.md", *DOCS]:
        text = page.read_text()
        for word in ("../shared", "DESIGN.md", "FMI-NOTES"):
            assert word not in text, (page.name, word)
