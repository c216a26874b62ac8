"""Every config error path gives `file: section.field: …` and exit code 2, no traceback."""

import subprocess
import sys
from pathlib import Path

import msgspec
import pytest

from runtime import ConfigError, load_config
from runtime.config import ServiceEntry, service_config

pytestmark = pytest.mark.timeout(60)
HERE = Path(__file__).parent
ROOT = HERE.parent.parent


def cfg(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[runtime]\nrobot = 3\n", "runtime.robot: expected str, got int"),
        ("[runtime]\nclock = 'moon'\n", "runtime.clock: invalid enum value 'moon'"),
        ("[runtime]\nrobbot = 'ugv'\n", "runtime.robbot: unknown field"),
        ("[zenoh]\nlisten = 'tcp/127.0.0.1:7447'\n", "zenoh.listen: expected array, got str"),
        ("[zenoh]\nlisten = [1]\n", "zenoh.listen[0]: expected str, got int"),
        ("[zenoh]\nmode = 'satellite'\n", "zenoh.mode: invalid enum value 'satellite'"),
        ("[bogus]\nx = 1\n", "bogus: unknown section"),
        ("[services.a]\nperiod = 1\n", "services.a.use: expected 'package.module:Class'"),
        ("[services.a]\nuse = 'x:Y'\nprocess = 'thread'\n", "services.a.process: expected"),
        ("services = 3\n", "services: expected a table, got int"),
        ("[runtime\nrobot='x'\n", "invalid TOML"),
    ],
)
def test_bad_runtime_fields_name_file_and_field(tmp_path, text, expected):
    p = cfg(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert str(err.value).startswith(f"{p}: ")
    assert expected in str(err.value)
    assert err.value.exit_code == 2


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "nope.toml")


class ArmConfig(msgspec.Struct, kw_only=True):
    host: str = "127.0.0.1"
    speed: float = 0.25
    joints: list[float] = msgspec.field(default_factory=lambda: [0.0] * 6)


@pytest.mark.parametrize(
    ("fields", "expected"),
    [
        ({"speed": "fast"}, "f.toml: services.arm.speed: expected float, got str"),
        ({"joints": [0, "a"]}, "f.toml: services.arm.joints[1]: expected float, got str"),
        ({"sped": 1.0}, "f.toml: services.arm.sped: unknown field"),
    ],
)
def test_bad_service_fields_name_the_service_table(fields, expected):
    entry = ServiceEntry(name="arm", use="x:Y", fields=fields)
    with pytest.raises(ConfigError) as err:
        service_config(entry, ArmConfig, "f.toml")
    assert str(err.value).startswith(expected)


def test_defaults_fill_every_field():
    entry = ServiceEntry(name="arm", use="x:Y", fields={"speed": 1})
    c = service_config(entry, ArmConfig, "f.toml")
    assert c == ArmConfig(speed=1.0)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", "import sys; from runtime.cli import main; sys.exit(main())", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={"PYTHONPATH": str(HERE), "PATH": "/usr/bin"},
    )


def test_cli_reports_a_bad_field_on_one_line_with_exit_2(tmp_path):
    p = cfg(tmp_path, "[services.echo]\nuse = 'svc_fixture:Echo'\nperiod = 'often'\n")
    r = run_cli("config", "show", str(p))
    assert r.returncode == 2
    assert r.stderr.strip() == f"error: {p}: services.echo.period: expected float, got str"
    assert "Traceback" not in r.stderr


def test_config_show_prints_every_default(tmp_path):
    p = cfg(tmp_path, "[services.echo]\nuse = 'svc_fixture:Echo'\n")
    r = run_cli("config", "show", "--json", str(p))
    assert r.returncode == 0, r.stderr
    import json

    data = json.loads(r.stdout)
    assert data["runtime"]["namespace"] == "bw"
    assert data["zenoh"]["multicast_scouting"] is False
    assert data["services"]["echo"] == {
        "use": "svc_fixture:Echo",
        "process": "shared",
        "period": 0.05,
        "stream": "echo/tick",
    }


@pytest.mark.parametrize("path", sorted((ROOT / "configs").glob("*.toml")), ids=lambda p: p.name)
def test_shipped_configs_are_valid(path):
    r = run_cli("config", "show", str(path))
    assert r.returncode == 0, r.stderr
