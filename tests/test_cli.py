"""The command line: `check` on every asset, one-line errors with exit 2, `run` end to end."""

from __future__ import annotations

import glob
import importlib
import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

from solver import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ASSETS = sorted(glob.glob(os.path.join(ROOT, "assets", "*.toml")))
TWO_DISK = os.path.join(ROOT, "assets", "two_disk_shaft.toml")


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "solver", *args], capture_output=True, text=True, cwd=ROOT,
        timeout=timeout,
    )


def _simulate_available() -> bool:
    # find_spec does not import solver.simulate: importing the submodule in this process
    # would shadow the lazy `solver.simulate` function with the module for other tests.
    try:
        return importlib.util.find_spec("solver.runner") is not None
    except ImportError:
        return False


needs_simulate = pytest.mark.skipif(not _simulate_available(), reason="solver.simulate not written yet")


def assert_one_line_error(p: subprocess.CompletedProcess, *parts: str) -> str:
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    line = lines[0]
    assert line.startswith("error: "), line
    for part in parts:
        assert part in line, (part, line)
    return line


# --------------------------------------------------------------------------------------
# check


@pytest.mark.parametrize("path", ASSETS, ids=os.path.basename)
def test_check_every_asset(path, capsys):
    assert cli.main(["check", path]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "bodies:" in out and "shafts:" in out and "massless:" in out


def test_check_subprocess_summary():
    p = run_cli("check", "assets/locomotive.toml")
    assert p.returncode == 0, p.stderr
    assert "bodies:   10" in p.stdout
    assert "shafts:   6" in p.stdout
    assert "massless: 3 (1 couplings, 2 gears)" in p.stdout
    assert "gear ratio: 4.857" in p.stdout
    assert p.stderr == ""


def test_check_car_ratio(capsys):
    assert cli.main(["check", os.path.join(ROOT, "assets", "car.toml")]) == 0
    out = capsys.readouterr().out
    assert "bodies:   17" in out and "shafts:   11" in out and "gear ratio: 14.05" in out


def test_check_bad_file_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    with open(TWO_DISK, encoding="utf-8") as fh:
        bad.write_text(fh.read().replace("inertia = 0.02", "inertia = -0.02"))
    p = run_cli("check", str(bad))
    assert_one_line_error(p, str(bad), "bodies 'disk2'", "field 'inertia'", "-0.02", "> 0 [kg m^2]")


def test_check_syntax_error_one_line(tmp_path):
    bad = tmp_path / "syntax.toml"
    bad.write_text('name = "x"\n[[bodies]\nname = "a"\n')
    p = run_cli("check", str(bad))
    assert_one_line_error(p, "syntax.toml", "TOML syntax error", "line 2")


def test_check_missing_file():
    p = run_cli("check", "no/such/file.toml")
    assert_one_line_error(p, "no/such/file.toml", "cannot read")


def test_check_with_set(capsys):
    assert cli.main(["check", TWO_DISK, "--set", "disk1.inertia=0.5"]) == 0
    assert cli.main(["check", TWO_DISK, "--set", "disk1.inertia=-1"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        f"error: {TWO_DISK}: bodies 'disk1': field 'inertia': got -1.0, must be > 0 [kg m^2]"
    )


def test_bad_set_syntax(capsys):
    assert cli.main(["check", TWO_DISK, "--set", "disk1.inertia"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "NAME.FIELD=VALUE" in err


def test_set_unknown_field(capsys):
    assert cli.main(["check", TWO_DISK, "--set", "disk1.inertai=1"]) == 2
    err = capsys.readouterr().err
    assert "bodies 'disk1'" in err and "field 'inertai'" in err and "did you mean 'inertia'" in err


def test_usage_error_is_one_line():
    p = run_cli("frobnicate")
    assert_one_line_error(p, "invalid choice")
    p = run_cli("run")
    assert_one_line_error(p, "file")


def test_help_lists_commands():
    p = run_cli("--help")
    assert p.returncode == 0
    assert "run" in p.stdout and "check" in p.stdout


def test_modes_hook_is_optional():
    """The modes subcommand is registered only through solver.modal.add_cli_command."""
    import argparse

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cli._add_modes_command(sub)  # must not raise whether or not solver.modal exists
    try:
        importlib.import_module("solver.modal")
    except ImportError:
        assert "modes" not in sub.choices
    else:
        assert "modes" in sub.choices


# --------------------------------------------------------------------------------------
# run (needs the lead's solver.simulate)


@needs_simulate
def test_run_two_disk_csv(tmp_path):
    out = tmp_path / "out.csv"
    p = run_cli("run", "assets/two_disk_shaft.toml", "--duration", "0.01", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "shaft.torque" in p.stdout
    for col in ("max", "min", "mean", "rms"):
        assert col in p.stdout
    assert "Traceback" not in p.stderr
    header = out.read_text().splitlines()[0].split(",")
    assert header[0] == "t"
    assert "shaft.torque" in header and "disk1.speed" in header and "disk2.angle" in header
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[1] == len(header)
    assert data[-1, 0] == pytest.approx(0.01, abs=2e-4)
    assert data[0, header.index("disk1.speed")] == pytest.approx(1.0)


@needs_simulate
def test_run_two_disk_npz(tmp_path):
    out = tmp_path / "out.npz"
    p = run_cli("run", "assets/two_disk_shaft.toml", "--duration", "0.01", "--time-step", "2e-5",
                "--output-step", "1e-4", "--out", str(out))
    assert p.returncode == 0, p.stderr
    with np.load(out) as z:
        assert list(z.keys())[0] == "t"
        assert "shaft.torque" in z
        assert z["t"][1] - z["t"][0] == pytest.approx(1e-4)


@needs_simulate
def test_run_prints_gear_summary():
    p = run_cli("run", "assets/locomotive.toml", "--duration", "0.02")
    assert p.returncode == 0, p.stderr
    assert "mesh1" in p.stdout and "mesh2" in p.stdout
    assert "impacts" in p.stdout and "out of contact" in p.stdout


@needs_simulate
def test_run_set_changes_the_model(tmp_path):
    out = tmp_path / "stiff.npz"
    p = run_cli("run", "assets/two_disk_shaft.toml", "--duration", "0.01", "--set",
                "disk1.initial_speed=2.0", "--out", str(out))
    assert p.returncode == 0, p.stderr
    with np.load(out) as z:
        assert z["disk1.speed"][0] == pytest.approx(2.0)


@needs_simulate
def test_run_time_step_too_large_is_one_line():
    p = run_cli("run", "assets/two_disk_shaft.toml", "--duration", "0.01", "--time-step", "1e-3")
    assert_one_line_error(p, "time_step", "shaft")


@needs_simulate
def test_run_negative_duration_is_one_line():
    p = run_cli("run", "assets/two_disk_shaft.toml", "--duration", "-1")
    assert_one_line_error(p, "field 'duration'", "-1", "> 0 [s]")


@needs_simulate
def test_run_bad_out_extension():
    p = run_cli("run", "assets/two_disk_shaft.toml", "--duration", "0.01", "--out", "x.txt")
    assert_one_line_error(p, ".csv or .npz")


def test_progress_bar_draws_and_closes():
    import io

    stream = io.StringIO()
    bar = cli._ProgressBar(stream, "demo", width=10)
    bar(0.5)
    bar(1.0)
    bar.close()
    text = stream.getvalue()
    assert "demo [#####.....]" in text and "100.0 %" in text and text.endswith("\n")
