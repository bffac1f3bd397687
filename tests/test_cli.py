"""The console script, run as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from companion.config import DEFAULT_CONFIG_PATH


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "companion.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_check_config_accepts_the_default_file():
    result = run("check-config", str(DEFAULT_CONFIG_PATH))
    assert result.returncode == 0, result.stderr
    assert "valid" in result.stdout


def test_check_config_accepts_the_vehicle_file(tmp_path: Path):
    """As installed: its Zenoh files at /etc/companion/zenoh (here, the repository's)."""
    orin = tmp_path / "orin.yaml"
    zenoh_dir = str(DEFAULT_CONFIG_PATH.parent / "zenoh")
    text = (DEFAULT_CONFIG_PATH.parent / "orin.yaml").read_text()
    text = text.replace("/var/log/companion/flights", str(tmp_path / "flights"))
    orin.write_text(text.replace("/etc/companion/zenoh", zenoh_dir))
    result = run("check-config", str(orin))
    assert result.returncode == 0, result.stderr
    assert "valid" in result.stdout


def test_the_vehicle_file_with_auto_engage_refuses_to_start_and_says_why(tmp_path: Path):
    orin = (DEFAULT_CONFIG_PATH.parent / "orin.yaml").read_text()
    bad = tmp_path / "orin.yaml"
    bad.write_text(orin.replace("engage: pilot ", "engage: auto  "))
    result = run("run", "--config", str(bad))
    assert result.returncode == 2  # systemd: RestartPreventExitStatus=2
    assert "refusing to start" in result.stderr
    assert "px4.engage = auto arms and takes off by itself" in result.stderr


def _configs_the_machine_cannot_run(tmp_path: Path) -> dict[str, tuple[str, str]]:
    a_file = tmp_path / "not-a-directory"
    a_file.write_text("")
    return {
        "log_is_a_file": (
            f"flight_log:\n  directory: {a_file}\n",
            "flight_log.directory",
        ),
        "log_under_a_file": (
            f"flight_log:\n  directory: {a_file}/flights\n",
            "flight_log.directory",
        ),
        "stall_after_systemd": ("loop:\n  stall_timeout_s: 2.5\n", "loop.stall_timeout_s"),
        "bind_address": ("operator:\n  bind_address: localhost:99\n", "operator.bind_address"),
    }


def test_what_the_machine_cannot_run_is_refused_by_check_config_and_run(tmp_path: Path):
    """Issue 13, item 9: a log directory that is a file made ``run`` die with a traceback and
    exit 1 (which systemd restarts); a stall timeout past WatchdogSec was accepted."""
    for name, (text, key) in _configs_the_machine_cannot_run(tmp_path).items():
        cfg = tmp_path / f"{name}.yaml"
        cfg.write_text(text)
        for command in (["check-config", str(cfg)], ["run", "--config", str(cfg)]):
            result = run(*command)
            assert result.returncode == 2, (name, command, result.stderr)
            assert key in result.stderr, (name, result.stderr)
            assert "Traceback" not in result.stderr


def test_check_config_explains_a_bad_file(tmp_path: Path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("cbf:\n  p0: 3.0\n  kapa: 1.0\n")
    result = run("check-config", str(bad))
    assert result.returncode == 2
    assert "cbf.kapa" in result.stderr


def test_bench_cbf_prints_a_table_and_writes_json(tmp_path: Path):
    out = tmp_path / "cbf.json"
    result = run("bench", "cbf", "--quick", "--no-torch", "--sizes", "10,400", "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert "median / p99" in result.stdout
    data = json.loads(out.read_text())
    assert [row["n"] for row in data["rows"]] == [10, 400]
    for row in data["rows"]:
        assert row["composition"]["median_us"] > 0.0
        assert row["qp_on_status"] == "solved"
        assert row["qp_off_status"] == "inactive"


def test_bench_sim_compares_lidars_side_by_side(tmp_path: Path):
    out = tmp_path / "sim.json"
    result = run(
        "bench", "sim", "--scenarios", "hallway", "--lidars", "32x512", "16x256",
        "--duration-s", "2", "--json", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "ms / sim s" in result.stdout
    rows = json.loads(out.read_text())["rows"]
    assert [r["lidar"] for r in rows] == ["32x512", "16x256"]
    assert rows[0]["ratio_to_first"] == 1.0
    assert all(r["ms_per_simulated_s"] > 0 and r["campaign_minutes"] > 0 for r in rows)


def test_sim_refuses_a_malformed_lidar():
    result = run("sim", "hallway", "--fast", "--lidar", "64by1024")
    assert result.returncode == 2
    assert "BEAMSxCOLUMNS" in result.stderr


def test_sim_refuses_an_unknown_scenario_and_lists_the_built_in_ones():
    result = run("sim", "no-such-scenario")
    assert result.returncode == 2
    assert "hallway" in result.stderr
    assert "forest" in result.stderr


def test_plot_explains_a_missing_or_empty_log(tmp_path: Path):
    result = run("plot", str(tmp_path / "missing.mcap"))
    assert result.returncode == 2
    assert "no flight log" in result.stderr
    from companion.flightlog.log import FlightLog

    log = FlightLog(tmp_path)
    log.close()
    result = run("plot", str(log.path))
    assert result.returncode == 2
    assert "nothing to plot" in result.stderr


def test_plot_draws_the_figures_of_a_log(tmp_path: Path):
    from companion.flightlog.log import FlightLog

    log = FlightLog(tmp_path)
    for i in range(100):
        log.put(
            "/control",
            i * 0.01,
            {
                "t_s": i * 0.01,
                "state": "flying",
                "position_ned_m": [i * 0.01, 0.0, -1.3],
                "velocity_ned_m_s": [1.0, 0.0, 0.0],
                "command_velocity_ned_m_s": [1.0, 0.0, 0.0],
                "u_ref": [0.0, 0.0, 0.0, 0.0],
                "u_safe": [0.1, 0.0, 0.0, 0.0],
                "h1": 1.0,
                "h2": 2.0,
                "nu0_min": 1.0,
                "nu1_min": 1.0,
                "nu2_min": 1.0,
            },
        )
    log.close()
    result = run("plot", str(log.path), "--out", str(tmp_path / "fig"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "fig" / "path.png").is_file()
    assert (tmp_path / "fig" / "constraints.png").is_file()


def test_the_invalid_config_of_a_disabled_filter_on_a_vehicle_link_is_refused(tmp_path: Path):
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(
        "px4: {connection_url: 'serial:///dev/ttyTHS1:921600'}\nfilter: {enabled: false}\n"
    )
    result = run("check-config", str(cfg))
    assert result.returncode == 2
    assert "filter.enabled" in result.stderr
    assert "loopback" in result.stderr


def test_make_certs_writes_a_pki_and_never_replaces_a_ca(tmp_path: Path):
    result = run("make-certs", str(tmp_path / "tls"), "--vehicle-host", "drone.local", "10.0.0.2")
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in (tmp_path / "tls").iterdir())
    assert names == sorted(
        f"{n}.{e}"
        for n in ("ca", "vehicle", "ground-station", "lidar-bridge")
        for e in ("pem", "key")
    )
    assert ((tmp_path / "tls" / "vehicle.key").stat().st_mode & 0o777) == 0o600
    again = run("make-certs", str(tmp_path / "tls"))
    assert again.returncode == 2
    assert "refusing to replace" in again.stderr
