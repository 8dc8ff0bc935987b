"""docker/: the compose file and Dockerfiles agree with the CLIs they run.

There is no Docker engine on the test machines; where the docker CLI has the compose plugin,
`docker compose config` validates the file too.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from companion.cli import build_parser as companion_parser
from ecoswarm.cli import SUBCOMMANDS
from firmware_sitl.cli import build_parser as sitl_parser
from gcs.cli import build_parser as gcs_parser

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker" / "compose.yaml"
PARSERS = {"sitl": sitl_parser, "companion": companion_parser, "gcs": gcs_parser}


def _entrypoint(dockerfile: Path) -> list[str]:
    lines = [ln for ln in dockerfile.read_text().splitlines() if ln.startswith("ENTRYPOINT")]
    assert len(lines) == 1, f"{dockerfile.name}: one ENTRYPOINT expected"
    return yaml.safe_load(lines[0].removeprefix("ENTRYPOINT"))


def test_compose_services_build_and_run_real_commands():
    spec = yaml.safe_load(COMPOSE.read_text())
    assert set(spec["services"]) == {"sitl", "companion", "gcs"}
    for name, svc in spec["services"].items():
        dockerfile = ROOT / svc["build"]["dockerfile"]
        assert dockerfile.exists(), dockerfile
        program, subcommand = _entrypoint(dockerfile)
        assert program == "ecoswarm" and subcommand == name and subcommand in SUBCOMMANDS
        PARSERS[name]().parse_args(svc["command"])  # argparse exits on an unknown flag
        for dep in svc.get("depends_on", []):
            assert dep in spec["services"]


def test_compose_wiring_matches_the_ports():
    svc = yaml.safe_load(COMPOSE.read_text())["services"]
    assert "tcp:sitl:5760" in svc["companion"]["command"]
    assert "tcp:sitl:5770" in svc["companion"]["command"]
    assert "udp:gcs:14550" in svc["companion"]["command"]
    assert "http://companion:8100" in svc["gcs"]["command"]


@pytest.mark.skipif(shutil.which("docker") is None, reason="no docker CLI")
def test_docker_compose_config_validates():
    probe = subprocess.run(["docker", "compose", "version"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip("docker CLI without the compose plugin")
    result = subprocess.run(["docker", "compose", "-f", str(COMPOSE), "config", "-q"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
