"""The pipeline's front door: bad input is refused before any work (exit 2, one line, no traceback),
two dataset folders of one name never share outputs, and Ctrl-C stops cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rspose.stages.entry import SOURCE_FILE, SourceConflict, claim_build_folder, guarded, one_line

ROOT = Path(__file__).resolve().parents[1]
KITTI = ROOT.parent / "shared" / "datasets" / "kitti-seq1"
needs_kitti = pytest.mark.skipif(not (KITTI / "dataset.yaml").is_file(), reason="kitti-seq1 not available")


def test_claim_build_folder(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    build = tmp_path / "build" / "same-name"
    claim_build_folder(build, a)
    claim_build_folder(build, a)  # the same folder again: fine
    assert json.loads((build / SOURCE_FILE).read_text())["dataset"] == str(a.resolve())
    with pytest.raises(SourceConflict) as e:
        claim_build_folder(build, b)
    assert str(a.resolve()) in str(e.value) and str(b.resolve()) in str(e.value)
    claim_build_folder(tmp_path / "build" / "other-name", b)  # under another name: fine


def test_guarded_exit_codes(capsys):
    from rspose.config import ConfigError

    def bad():
        raise ConfigError("x.yaml: unknown key 'a.b'\nsecond line")

    with pytest.raises(SystemExit) as e:
        guarded(bad)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err == "error: x.yaml: unknown key 'a.b' (and 1 more problems)\n"

    def interrupted():
        raise KeyboardInterrupt

    with pytest.raises(SystemExit) as e:
        guarded(interrupted)
    assert e.value.code == 130 and len(capsys.readouterr().err.splitlines()) == 1

    def bug():
        raise ZeroDivisionError("ours")

    with pytest.raises(ZeroDivisionError):  # a bug of ours keeps its traceback
        guarded(bug)
    assert one_line(ValueError("")) == "ValueError"


@needs_kitti
def test_same_name_from_another_folder_is_refused(tmp_path):
    build = tmp_path / "build"
    (build / "kitti-seq1").mkdir(parents=True)
    (build / "kitti-seq1" / SOURCE_FILE).write_text(json.dumps({"dataset": "/elsewhere/kitti-seq1"}))
    cmd = [sys.executable, "-m", "pipeline.run", "--dataset", str(KITTI), "--build", str(build),
           "--reports", str(tmp_path / "reports"), "--workers", "1"]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert "/elsewhere/kitti-seq1" in p.stderr and str(KITTI.resolve()) in p.stderr
    assert not (tmp_path / "reports").exists()


@needs_kitti
@pytest.mark.heavy
def test_broken_variants_are_refused():
    """>= 30 broken copies of kitti-seq1 (scripts/check_front_door.py), three of them through make."""
    p = subprocess.run([sys.executable, "scripts/check_front_door.py", "--make", "3"], capture_output=True,
                       text=True, cwd=ROOT, timeout=1200)
    last = p.stdout.strip().splitlines()[-1]
    n_pass, n_fail = (int(w) for w in last.replace(",", "").split()[::2][:2])
    assert p.returncode == 0 and n_fail == 0 and n_pass >= 30, p.stdout


def _default_sigint() -> None:
    """A job started with ``&`` inherits SIGINT ignored, and Python then keeps it ignored: a user's
    Ctrl-C is what this test sends, so the pipeline starts with the terminal's default."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@needs_kitti
def test_ctrl_c_stops_cleanly(tmp_path):
    """SIGINT to the process group mid-stage: exit 130, one line, no traceback, nothing published."""
    build = tmp_path / "build"
    p = subprocess.Popen([sys.executable, "-m", "pipeline.run", "--dataset", str(KITTI), "--build", str(build),
                          "--reports", str(tmp_path / "reports"), "--workers", "2", "--no-progress"], cwd=ROOT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=_default_sigint)
    lines: list[str] = []
    started = threading.Event()

    def read():
        for line in p.stderr:
            lines.append(line.rstrip("\n"))
            if "[features] running" in line:
                started.set()

    reader = threading.Thread(target=read)
    reader.start()
    assert started.wait(120), lines
    time.sleep(2.0)  # inside the features stage
    os.killpg(p.pid, signal.SIGINT)
    p.wait(timeout=120)
    reader.join()
    errors = [ln for ln in lines if not ln.startswith("[")]
    assert p.returncode == 130, lines
    assert errors == ["interrupted: no partial stage output was published"], lines
    stage_dir = build / "kitti-seq1"
    assert not (stage_dir / "features").exists()
    assert not [q for q in stage_dir.iterdir() if q.name.startswith(".features.tmp")]
