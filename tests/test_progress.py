"""Progress lines on stderr for long relaxations (silent with --quiet, never on stdout), and
a run interrupted by Ctrl-C that leaves nothing half-written."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from polymech.cli import main


@pytest.fixture(scope="module")
def mesh(tmp_path_factory):
    d = tmp_path_factory.mktemp("prog")
    assert main(["generate", "voronoi", "--cells", "60", "--seed", "3", "-o",
                 str(d / "v.vtu")]) == 0
    return d


def _run(args, cwd, delay="0"):
    env = dict(os.environ, POLYMECH_PROGRESS_DELAY=delay)
    return subprocess.run([sys.executable, "-m", "polymech.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_progress_lines_on_stderr(mesh):
    p = _run(["moduli", "v.vtu", "--p0", "3.5", "--r", "1"], mesh)
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("polymech: relax")]
    assert lines, p.stderr
    last = lines[-1]
    for word in ("it", "E", "max force", "T1", "T2", " s"):
        assert word in last
    assert "polymech: relax" not in p.stdout


def test_quiet_and_json(mesh):
    p = _run(["moduli", "v.vtu", "--p0", "3.5", "--r", "1", "--quiet"], mesh)
    assert p.returncode == 0 and p.stderr == ""
    p = _run(["moduli", "v.vtu", "--p0", "3.5", "--r", "1", "--json"], mesh)
    assert p.returncode == 0
    json.loads(p.stdout)  # exactly one JSON object on stdout, progress on stderr
    assert "polymech: relax" in p.stderr


def test_ctrl_c_keeps_nothing_half_written(tmp_path):
    # 10^4 cells: a relaxation of ~40 s, well beyond the interrupt at 4 s (3000 cells
    # relaxed in about 4 s once assembly and T1 batches got faster, and the run finished first)
    assert main(["generate", "voronoi", "--cells", "10000", "--seed", "1", "-o",
                 str(tmp_path / "big.vtu")]) == 0
    proc = subprocess.Popen([sys.executable, "-m", "polymech.cli", "moduli", "big.vtu", "--p0",
                             "3.5", "--r", "1", "-o", "out.h5", "-q"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # Ctrl-C as at a terminal, even where the test runner was started
                            # in the background (which ignores SIGINT, and children inherit it)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(4.0)
    assert proc.poll() is None, "finished before the interrupt"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["polymech: interrupted"]
    assert sorted(os.listdir(tmp_path)) == ["big.vtu"]  # no results file, no temporary
