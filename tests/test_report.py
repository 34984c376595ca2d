"""The run report (``report.html``) in a real browser, and the training log files.

Oracle: headless Chromium (Debian's ``chromium``; ``.ci/run`` installs it,
the browser tests skip without it) loads the page from the run folder and
reports, through the page's own ``data-loaded`` mark, whether every image and
the video decoded; a folder with the video removed must be reported as
missing it.
"""

from __future__ import annotations

import csv
import html
import json
import os
import re
import shutil
import subprocess
import sys
import types
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from pibb_tl import report
from pibb_tl.cli import main

BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "run"
    assert main(["train", "case1", "--restarts", "1", "--video", "--quiet", "--out", str(out)]) == 0
    return out


def _loaded(folder: Path) -> list[dict]:
    """What the page says it loaded, in headless Chromium."""
    out = subprocess.run(
        [BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
         "--allow-file-access-from-files", "--virtual-time-budget=15000", "--dump-dom",
         (folder / report.REPORT_NAME).as_uri()],
        capture_output=True, text=True, timeout=120,
    )
    mark = re.search(r'data-loaded="([^"]*)"', out.stdout)
    assert mark, f"the page never marked what it loaded: {out.stderr[-2000:]}"
    return json.loads(html.unescape(mark.group(1)))


def test_the_report_names_its_files_relatively(run: Path) -> None:
    page = (run / report.REPORT_NAME).read_text()
    assert "case1: <span" in page and "satisfied" in page and "(A T B)" in html.unescape(page)
    sources = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert {"learning_curve.png", "paths.png", "video.mp4", "result.json", "theta.npy"} <= set(sources)
    assert all(not s.startswith(("/", "file:", "http")) for s in sources)  # the folder moves whole
    assert all((run / s).is_file() for s in sources)


@pytest.mark.skipif(BROWSER is None, reason="no chromium (apt-get install chromium); .ci/run installs it")
def test_the_report_opens_in_a_real_browser_with_every_image_and_the_video(run: Path, tmp_path: Path) -> None:
    loaded = _loaded(run)
    assert {x["src"] for x in loaded} == {"learning_curve.png", "paths.png", "video.mp4"}
    assert all(x["ok"] for x in loaded), loaded
    # the check can fail: the same page without its video says so
    broken = tmp_path / "broken"
    shutil.copytree(run, broken)
    (broken / "video.mp4").unlink()
    (broken / "paths.png").write_bytes(b"not a png")
    assert {x["src"]: x["ok"] for x in _loaded(broken)} == {"learning_curve.png": True, "paths.png": False,
                                                            "video.mp4": False}


def test_the_training_log_is_a_csv_of_updates(run: Path) -> None:
    summary = json.loads((run / "result.json").read_text())
    with open(run / report.LOG_NAME, newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == report.LOG_COLUMNS
    assert len(rows) == summary["updates"] and [int(r["update"]) for r in rows] == list(range(1, len(rows) + 1))
    assert {r["chosen"] for r in rows} == {"1"} and rows[0]["route"] == "-".join(summary["route"])
    assert all(float(r["mean_cost"]) >= 0 for r in rows)


def test_tensorboard_events_when_a_writer_is_installed(run: Path, monkeypatch, tmp_path: Path) -> None:
    """A stand-in ``tensorboardX`` records what the report writes (the real one writes event files)."""
    written: dict[str, list] = {}

    class SummaryWriter:
        def __init__(self, logdir: str) -> None:
            self.logdir = logdir
            written[logdir] = []

        def add_scalar(self, tag: str, value: float, step: int) -> None:
            written[self.logdir].append((tag, value, step))

        def close(self) -> None:
            written[self.logdir].append("closed")

    monkeypatch.setitem(sys.modules, "tensorboardX", types.SimpleNamespace(SummaryWriter=SummaryWriter))
    out = tmp_path / "run"
    assert main(["train", "case1", "--restarts", "1", "--quiet", "--out", str(out)]) == 0
    (logdir,) = written
    assert Path(logdir) == out / "tensorboard" / "restart-0"
    with open(out / report.LOG_NAME, newline="") as f:
        costs = [float(r["mean_cost"]) for r in csv.DictReader(f)]
    assert written[logdir] == [("cost/mean", c, u) for u, c in enumerate(costs, start=1)] + ["closed"]
    assert "video.mp4" not in (out / report.REPORT_NAME).read_text()  # no --video, no video section


def test_a_rerun_removes_the_temporaries_a_killed_report_left(tmp_path: Path) -> None:
    # a kill while report.html, paths.png or training_log.csv was written leaves its temporary
    out = tmp_path / "run"
    assert main(["train", "case1", "--out", str(out), "--quiet", "--restarts", "1", "--max-updates", "5"]) in (0, 1)
    stale = [out / f".{name}.abc123.tmp" for name in (report.REPORT_NAME, report.PATHS_NAME, report.LOG_NAME)]
    for path in stale:
        path.write_bytes(b"half written")
    assert main(["train", "case1", "--out", str(out), "--quiet", "--restarts", "1", "--max-updates", "5"]) in (0, 1)
    assert not any(path.exists() for path in stale)
    assert (out / report.REPORT_NAME).is_file() and (out / report.PATHS_NAME).is_file()
