"""``-q`` / ``-v`` of the stage CLIs: quiet prints nothing on success, verbose prints more than the
default, and the default is the stage lines on stderr and the output folder on stdout."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rspose.stages import logs
from test_dataset import write_synthetic

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def features_cli(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    ds = write_synthetic(root / "ds")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)])}

    def run(*flags: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "pipeline.features", "--dataset", str(ds), "--build", str(root / "build"),
               "--reports", str(root / "reports"), "--workers", "1", *flags]
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
        assert p.returncode == 0, p.stderr
        return p

    return run


def test_quiet_prints_nothing_and_verbose_prints_more(features_cli):
    first = features_cli("-q")  # a real run of the stage
    assert first.stdout == "" and first.stderr == ""
    forced = features_cli("-q", "--force")
    assert forced.stdout == "" and forced.stderr == ""
    default = features_cli()  # cached now
    assert default.stdout.strip().endswith("features") and "[features] cached" in default.stderr
    assert "debug" not in default.stderr
    verbose = features_cli("-v")
    assert verbose.stdout == default.stdout
    assert len(verbose.stderr.splitlines()) > len(default.stderr.splitlines())
    assert "[features] cached" in verbose.stderr and "debug rspose.stages: [features] key " in verbose.stderr
    rerun = features_cli("--force")  # the default of a real run: running / done lines
    lines = [ln for ln in rerun.stderr.splitlines() if ln.startswith("[features]")]
    assert lines[0].startswith("[features] running (forced)") and lines[-1].startswith("[features] done in")


def test_configure_levels_and_format(capsys):
    log = logging.getLogger("rspose.stages.test")
    try:
        for level, shown in [(logs.QUIET, ["warning: w"]), (logs.NORMAL, ["i", "warning: w"]),
                             (logs.VERBOSE, ["debug rspose.stages.test: d", "i", "warning: w"])]:
            logs.configure(level)
            logs.configure(level)  # idempotent: one handler
            log.debug("d"), log.info("i"), log.warning("w")
            assert capsys.readouterr().err.splitlines() == shown
        assert logs.progress_off(logs.QUIET) and not logs.progress_off(logs.NORMAL)
        assert logs.verbosity(True, True) == logs.QUIET
        with pytest.raises(ValueError):
            logs.configure(5)
    finally:
        for name in logs.LOGGERS:
            lg = logging.getLogger(name)
            for h in list(lg.handlers):
                lg.removeHandler(h)
            lg.setLevel(logging.NOTSET)
            lg.propagate = True
