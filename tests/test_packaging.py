"""The wheel carries the licences, the typing marker and the streaming script.

The wheel is built once (``pip wheel``, PEP 517 with build isolation, from
a clean copy of the checkout's files so that no stale ``build/`` leaks in;
about 15 s), or taken from ``PIBB_TL_WHEEL`` when CI has built one.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.wheel


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    given = os.environ.get("PIBB_TL_WHEEL")
    if given:
        return zipfile.ZipFile(given)
    tmp = tmp_path_factory.mktemp("wheel")
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.split("\0")
    src = tmp / "src"
    for name in filter(None, files):
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp / "dist"),
                          str(src)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    (path,) = (tmp / "dist").glob("pibb_tl-*.whl")
    return zipfile.ZipFile(path)


def test_the_wheel_holds_the_licences_py_typed_and_the_stream_script(wheel: zipfile.ZipFile) -> None:
    names = set(wheel.namelist())
    (dist_info,) = {n.split("/")[0] for n in names if n.split("/")[0].endswith(".dist-info")}
    (data,) = {n.split("/")[0] for n in names if n.split("/")[0].endswith(".data")}

    # the project's licence, and the assets' own, in the metadata (PEP 639)
    licence = wheel.read(f"{dist_info}/licenses/LICENSE").decode()
    assert licence.startswith("MIT License") and "assets/ur5e/" in licence
    assert licence == (ROOT / "LICENSE").read_text()
    for asset in ("ur5e", "robotiq_2f85"):
        assert wheel.read(f"{dist_info}/licenses/assets/{asset}/LICENSE") == (ROOT / "assets" / asset / "LICENSE").read_bytes()
        assert f"pibb_tl/assets/{asset}/LICENSE" in names  # and beside the model it covers
    meta = Parser().parsestr(wheel.read(f"{dist_info}/METADATA").decode())
    assert meta["License-Expression"] == "MIT AND BSD-3-Clause AND BSD-2-Clause"
    assert set(meta.get_all("License-File")) == {"LICENSE", "assets/ur5e/LICENSE", "assets/robotiq_2f85/LICENSE"}
    classifiers = meta.get_all("Classifier")
    assert "Typing :: Typed" in classifiers and "Programming Language :: Python :: 3.11" in classifiers
    assert not any(c.startswith("License ::") for c in classifiers)  # PEP 639: the expression says it

    # typed (PEP 561), the streaming script as a command
    assert "pibb_tl/py.typed" in names
    script = wheel.read(f"{data}/scripts/stream_ur_rtde.py")
    # "#!python": the installer writes the environment's interpreter there
    assert script.startswith(b"#!python\n") and b"def main(" in script
    assert script.split(b"\n", 1)[1] == (ROOT / "scripts" / "stream_ur_rtde.py").read_bytes().split(b"\n", 1)[1]

    # the environments and the dm_control interface, inside the package
    for module in ("envs/vector.py", "envs/viewer.py", "envs/dm.py"):
        assert f"pibb_tl/{module}" in names
    assert not any(n.startswith(("envs/", "assets/", "scripts/", "tests/")) for n in names)


def test_the_wheel_holds_every_module_of_the_tree(wheel: zipfile.ZipFile) -> None:
    # a package missing from pyproject's list installs without its modules (pibb_tl.envs.robots once did)
    names = set(wheel.namelist())
    for folder, installed in (("pibb_tl", "pibb_tl"), ("envs", "pibb_tl/envs")):
        for path in (ROOT / folder).rglob("*.py"):
            inside = f"{installed}/{path.relative_to(ROOT / folder).as_posix()}"
            assert inside in names, f"the wheel lacks {inside}"
    for path in (ROOT / "pibb_tl" / "tasks").glob("*.toml"):
        assert f"pibb_tl/tasks/{path.name}" in names
