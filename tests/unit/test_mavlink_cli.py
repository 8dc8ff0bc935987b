"""`ecoswarm sitl` option handling (no sockets: the loopback transport only)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from firmware_sitl import cli

pytestmark = pytest.mark.unit


def test_defaults_are_the_thesis_home_and_port_5760() -> None:
    args = cli.build_parser().parse_args([])
    assert cli._home(args.home).latitude_deg == pytest.approx(44.418163)
    assert cli._home(args.home).longitude_deg == pytest.approx(26.086555)
    assert args.tcp_port_base == 5760 and args.instances == 1


@pytest.mark.parametrize("argv", [["--home", "1,2"], ["--home=95,0,0"], ["--param", "X"],
                                  ["--no-tcp"], ["--param", "ANGLE_MAX=500"],
                                  ["--instances", "0"]])
def test_bad_options_exit_2(argv: list[str], tmp_path: Path, capsys) -> None:
    assert cli.main([*argv, "--state-dir", str(tmp_path)]) == 2
    assert "ecoswarm sitl:" in capsys.readouterr().err


def test_runs_for_a_duration_on_loopback(tmp_path: Path, capsys) -> None:
    ready = tmp_path / "ready.json"
    code = cli.main(["--no-tcp", "--uri", "loop:cli-test", "--speedup", "0", "--duration", "1",
                     "--state-dir", str(tmp_path), "--ready-file", str(ready),
                     "--param", "WPNAV_SPEED=7"])
    assert code == 0
    entry = json.loads(ready.read_text())[0]
    assert entry["sysid"] == 1 and entry["uris"] == ["loop:cli-test"] and entry["tcp"] is None
    assert "ecoswarm-sitl ready instance=0 sysid=1" in capsys.readouterr().out
    assert not (tmp_path / "params_sysid1.json").exists()  # --param is not persisted


def test_spacing_places_instances_east_of_home() -> None:
    import pymap3d

    args = cli.build_parser().parse_args(["--instances", "3", "--spacing", "5"])
    assert args.spacing == 5.0
    home = cli._home(args.home)
    for i in range(3):
        p = cli._east_of(home, 5.0 * i)
        n, e, d = pymap3d.geodetic2ned(p.latitude_deg, p.longitude_deg, p.altitude_amsl_m,
                                       home.latitude_deg, home.longitude_deg,
                                       home.altitude_amsl_m)
        assert (n, e, d) == pytest.approx((0.0, 5.0 * i, 0.0), abs=1e-6)
