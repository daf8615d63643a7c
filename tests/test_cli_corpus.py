"""A corpus of bad command lines and values: each exits 2 with exactly one line on stderr that
names the problem, before any work is done, and writes nothing."""

import os
import subprocess
import sys

import pytest

from polymech.cli import main

BAD = [
    # numbers
    (["moduli", "h.vtu", "--p0", "3", "--r", "1e308"], "too large"),
    (["moduli", "h.vtu", "--p0", "1e200", "--r", "1"], "too large"),
    (["moduli", "h.vtu", "--p0", "nan", "--r", "1"], "finite"),
    (["moduli", "h.vtu", "--p0", "inf", "--r", "1"], "finite"),
    (["moduli", "h.vtu", "--p0", "three", "--r", "1"], "must be a number"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "-1"], "--r must be >= 0"),
    (["moduli", "h.vtu", "--r", "1"], "both p0 and r"),
    (["moduli", "h.vtu", "--p0", "3"], "both p0 and r"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--zero-tol", "-1"], "--zero-tol must be > 0"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--zero-tol", "0"], "--zero-tol must be > 0"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--zero-tol", "0.5"], "--zero-tol must be <="),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--t1-threshold", "-1"], "--t1-threshold must be > 0"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--t1-threshold", "0.9"], "--t1-threshold must be <="),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--force-tol", "0"], "--force-tol must be > 0"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--strain", "0.7"], "--strain must be <"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--strain", "x"], "must be a number"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--max-iter", "0"], "--max-iter must be >= 1"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--tension", "1e300"], "too large"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--box", "1", "0", "0"], "expected 4"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--box", "1", "0", "0", "nan"], "finite"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--solver", "magic"], "invalid choice"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--method", "guess"], "invalid choice"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "--scheme", "left"], "invalid choice"),
    # outputs (refused before any work)
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "-o", "/nonexistent/x.h5"], "does not exist"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "-o", "h.vtu"], "must end in .h5"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "-o", "out.vtu"], "must end in .h5"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "-o", "out"], "no suffix"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "-o", "adir.h5"], "is a directory"),
    (["moduli", "h.vtu", "--p0", "3", "--r", "1", "-o", "ro/x.h5"], "not writable"),
    (["generate", "hexagonal", "--nx", "2", "--ny", "2", "-o", "g.stl"], "must end in"),
    (["generate", "hexagonal", "--nx", "2", "--ny", "2", "-o", "/nonexistent/g.vtu"], "does not exist"),
    # inputs
    (["moduli", "missing.vtu", "--p0", "3", "--r", "1"], "no such file"),
    (["moduli", "bad.vtu", "--p0", "3", "--r", "1"], "not a readable"),
    (["moduli", "adir.h5", "--p0", "3", "--r", "1"], "is a directory"),
    (["check", "bad.vtu"], "not a readable"),
    (["check", "empty.vtu"], "empty"),
    # generators
    (["generate", "hexagonal", "--nx", "3", "--ny", "2", "-o", "x.vtu"], "even"),
    (["generate", "hexagonal", "--nx", "0", "--ny", "2", "-o", "x.vtu"], ">= 1"),
    (["generate", "hexagonal", "--nx", "2.5", "--ny", "2", "-o", "x.vtu"], "integer"),
    (["generate", "voronoi", "--cells", "0", "-o", "x.vtu"], ">= 3"),
    (["generate", "voronoi", "--cells", "10", "--seed", "-5", "-o", "x.vtu"], ">= 0"),
    (["generate", "phi", "--nx", "2", "--ny", "2", "--phi", "2.2", "-o", "x.vtu"], "--h"),
    (["generate", "phi", "--nx", "2", "--ny", "2", "--phi", "4", "--h", "1", "--w", "1",
      "-o", "x.vtu"], "--phi must be <"),
    (["generate", "phi", "--nx", "2", "--ny", "2", "--phi", "2.2", "--p0", "1", "-o", "x.vtu"],
     "no compatible"),
    (["generate", "tilted", "--nx", "2", "--ny", "2", "-o", "x.vtu"], "required"),
    (["generate", "cubic", "-o", "x.vtu"], "invalid choice"),
    # mean field
    (["meanfield", "--p0", "3"], "required"),
    (["meanfield", "--p0", "1e308", "--r", "1"], "too large"),
    (["meanfield", "--p0", "3", "--r", "-2"], "--r must be >= 0"),
    # usage
    (["frobnicate"], "invalid choice"),
    ([], "required"),
]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    assert main(["generate", "hexagonal", "--nx", "2", "--ny", "2", "-o", str(d / "h.vtu")]) == 0
    (d / "bad.vtu").write_text("this is not a mesh\n")
    (d / "empty.vtu").write_text("")
    (d / "adir.h5").mkdir()
    (d / "ro").mkdir()
    os.chmod(d / "ro", 0o555)
    return d


def test_corpus_is_large_enough():
    assert len(BAD) >= 40


@pytest.mark.parametrize("args, match", BAD, ids=[" ".join(a)[:60] for a, _ in BAD])
def test_bad_command_line_exit_2_one_line(workdir, args, match, capsys, monkeypatch):
    if os.geteuid() == 0 and "ro/x.h5" in args:
        pytest.skip("root writes into read-only folders")
    monkeypatch.chdir(workdir)
    before = set(os.listdir(workdir))
    try:
        code = main(args)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr()
    assert code == 2, (args, err)
    lines = [ln for ln in err.err.splitlines() if ln.strip()]
    assert len(lines) == 1, err.err
    assert "Traceback" not in err.err
    assert match in lines[0], lines[0]
    assert err.out == ""
    assert set(os.listdir(workdir)) == before  # nothing written


def test_real_executable_one_line(workdir):
    """Through the installed console script: one line, no warnings, no traceback."""
    for args in (["moduli", "h.vtu", "--p0", "3", "--r", "1e308"],
                 ["moduli", "bad.vtu", "--p0", "3", "--r", "1"],
                 ["moduli", "h.vtu", "--p0", "3", "--r", "1", "-o", "/nonexistent/x.h5", "--json"]):
        p = subprocess.run([sys.executable, "-m", "polymech.cli", *args], cwd=workdir,
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 2, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert p.stdout == ""


def test_version():
    from polymech import __version__

    p = subprocess.run([sys.executable, "-m", "polymech.cli", "--version"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == f"polymech {__version__}"


def test_closed_stdout_is_quiet(workdir):
    """Piped into a reader that stops early: no 'Broken pipe' error line, exit 141 like cat."""
    p = subprocess.run(f"{sys.executable} -m polymech.cli meanfield --p0 3 --r 1 | head -c 1",
                       shell=True, cwd=workdir, capture_output=True, text=True, timeout=60,
                       executable="/bin/bash")
    assert "Broken pipe" not in p.stderr and "Error" not in p.stderr, p.stderr
