"""The command line as a user runs it: help, version, config, `imu` end to end, errors."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from indoormap.cli.main import main
from indoormap.sim.walk import simulate_walk


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory):
    """A named scene: a short simulated walk (100 Hz, ~80 m, two floors)."""
    d = tmp_path_factory.mktemp("walk") / "w"
    simulate_walk(d, seed=3, rate_hz=100.0, length_m=80.0)
    return d


def test_help_lists_commands_and_examples(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "imu" in out and "simulate" in out and "Examples" in out


def test_imu_help_has_examples(capsys):
    assert main(["imu", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--building-azimuth" in out and "indoormap imu samples/session/imu.csv" in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("indoormap ")


def test_config_dump_is_toml(capsys):
    assert main(["config", "dump"]) == 0
    assert "imu" in tomllib.loads(capsys.readouterr().out)


def test_imu_end_to_end_contract(short_walk, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["-q", "imu", str(short_walk / "imu.csv"), "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    names = {p.name for p in out.iterdir()}
    assert {"trajectory.tum", "steps.csv", "zupt.csv", "summary.json", "track.png"} <= names
    inp = np.loadtxt(short_walk / "imu.csv", delimiter=",", skiprows=1)
    tum = np.loadtxt(out / "trajectory.tum", comments="#")
    assert tum.shape == (len(inp), 8)
    np.testing.assert_allclose(tum[:, 0], inp[:, 0], atol=1e-9)  # each line the sample's own stamp
    np.testing.assert_allclose(np.linalg.norm(tum[:, 4:8], axis=1), 1.0, atol=1e-5)
    # the contract's columns first; extra columns (heading_sd) after them
    assert (out / "steps.csv").read_text().splitlines()[0].startswith(
        "step,t_start,t_end,x,y,z,heading,stride,floor,stair")
    zupt = (out / "zupt.csv").read_text().splitlines()
    assert zupt[0] == "t,zero_velocity" and len(zupt) == len(inp) + 1
    s = json.loads((out / "summary.json").read_text())
    for key in ("distance_m", "duration_s", "steps", "stair_flights", "floors",
                "end_to_start_horizontal_m", "end_to_start_3d_m", "warnings", "config", "tool",
                "inputs", "repairs"):
        assert key in s, key
    assert s["distance_m"] > 50 and s["stair_flights"] >= 2
    assert (out / "track.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_file_is_one_line_exit_2(tmp_path, capsys):
    rc = main(["imu", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "nope.csv" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_existing_output_needs_overwrite(short_walk, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    rc = main(["imu", str(short_walk / "imu.csv"), "-o", str(out)])
    assert rc == 2 and "--overwrite" in capsys.readouterr().err


def test_bad_file_leaves_no_output(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,ax,ay,az,gx,gy,gz\n0,1,2,3,4,5,6\n0.01,1,x,3,4,5,6\n")
    rc = main(["imu", str(bad), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "bad.csv" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_bad_config_exit_2(tmp_path, capsys):
    c = tmp_path / "c.toml"
    c.write_text("[imu.heading]\nnope = 1\n")
    assert main(["--config", str(c), "config", "dump"]) == 2
    assert "imu.heading.nope" in capsys.readouterr().err


def test_unknown_option_is_usage_error_exit_2(capsys):
    assert main(["imu", "--bogus"]) == 2
    assert "No such option" in capsys.readouterr().err


def test_all_still_recording_is_named(tmp_path, capsys):
    """A sensor left on the desk: one line naming the file, exit 2, no output."""
    rng = np.random.default_rng(1)
    n = 3000
    t = np.arange(n) / 100.0
    acc = np.array([0.0, 0.0, 9.80665]) + 0.01 * rng.standard_normal((n, 3))
    gyro = 0.001 * rng.standard_normal((n, 3))
    p = tmp_path / "desk.csv"
    np.savetxt(p, np.column_stack([t, acc, gyro]), delimiter=",", header="t,ax,ay,az,gx,gy,gz",
               comments="", fmt="%.6f")
    rc = main(["imu", str(p), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "desk.csv" in err and "still from start to end" in err
    assert len(err.splitlines()) == 1 and not (tmp_path / "o").exists()


def test_bad_align_mode_is_config_error(short_walk, tmp_path, capsys):
    c = tmp_path / "c.toml"
    c.write_text('[imu.heading]\nalign_mode = "sideways"\n')
    rc = main(["--config", str(c), "imu", str(short_walk / "imu.csv"), "-o", str(tmp_path / "o")])
    assert rc == 2 and "align_mode" in capsys.readouterr().err


def test_outputs_are_ordinary_files(short_walk, tmp_path):
    import os
    import stat

    out = tmp_path / "out"
    assert main(["-q", "imu", str(short_walk / "imu.csv"), "-o", str(out), "--no-plot"]) == 0
    umask = os.umask(0)
    os.umask(umask)
    for f in out.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~umask, f.name
