"""The fast mode: the app's own tick and perception code on a simulated clock."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from companion.flightlog.log import read_log
from companion.sim.fast import run_fast
from companion.sim.scenario import load_scenario

EPS_M = 0.5
WALL_AHEAD = [
    {"type": "plane", "z": 0.0, "size": 40},
    {"type": "box", "center": [4.2, 0.0, -1.5], "size": [0.4, 6.0, 3.0]},
]


def _wall(duration_s: float = 10.0):
    return load_scenario("hallway").with_changes(
        name="wall", scene=WALL_AHEAD, duration_s=duration_s, expect_hover_at_end=False
    )


def test_the_hallway_on_a_simulated_clock(tmp_path) -> None:
    s = run_fast(load_scenario("hallway").with_changes(duration_s=22.0), tmp_path)
    assert s["mode"] == "fast"
    assert not s["collision"]
    assert s["min_distance_m"] >= EPS_M
    assert s["final_position_ned_m"][0] > 15.0  # it flew down the hallway
    assert s["min_nu0"] > 0.0
    log = read_log(s["flight_log"])
    # Point C: over the 0.7 m box on the centreline at x = 14, not around it.
    over = [
        m["position_ned_m"] for m in log["/control"] if abs(m["position_ned_m"][0] - 14.0) < 0.3
    ]
    assert over
    assert min(-p[2] for p in over) >= 0.7 + EPS_M - 0.05  # the box's top plus eps
    assert max(abs(p[1]) for p in over) < 0.8  # above the box (it spans |east| < 0.8 m)
    assert len(log["/cloud"]) >= 10  # a decimated scan about once a second
    assert max(len(c["points_ned_m"]) for c in log["/cloud"]) > 100
    control = log["/control"]
    assert len(control) > 1500  # 100 Hz of simulated time
    assert any(m["active"] for m in control)  # the filter acted on LiDAR obstacles


def test_the_wall_stops_it_with_the_filter_and_not_without(tmp_path) -> None:
    on = run_fast(_wall(), tmp_path / "on")
    off = run_fast(_wall(), tmp_path / "off", filter_enabled=False)
    assert not on["collision"]
    assert on["min_distance_m"] >= EPS_M
    assert on["hover_at_end"]["hovering"]
    assert off["collision"]
    # What the flight log shows of it (Foxglove's 3D panel draws these): each obstacle set
    # weighted row by row, and at the wall the virtual obstacle (17) ahead, near its face.
    log = read_log(on["flight_log"])
    sets = [o for o in log["/obstacles"] if o["points_ned_m"]]
    assert sets
    for obstacles in sets:
        assert len(obstacles["weights"]) == len(obstacles["points_ned_m"])
        for row in set(obstacles["rows"]):
            pairs = zip(obstacles["weights"], obstacles["rows"], strict=True)
            total = sum(w for w, r in pairs if r == row)
            assert total == pytest.approx(1.0)
    near = [m for m in log["/control"] if m["position_ned_m"][0] > 3.0 and m["h1"] is not None]
    assert near
    virtual = near[-1]["virtual_obstacle_ned_m"]
    assert virtual is not None
    assert 3.9 <= virtual[0] <= 4.5  # the wall's face is at north 4.0


@pytest.mark.flight
def test_a_fast_campaign_from_the_command_line(tmp_path) -> None:
    path = tmp_path / "wall.yaml"
    path.write_text(yaml.safe_dump(_wall(8.0).model_dump(mode="json")))
    out = tmp_path / "campaign"
    proc = subprocess.run(
        [sys.executable, "-m", "companion.cli", "campaign", str(path), "--runs", "2",
         "--jobs", "2", "--fast", "--lidar", "32x512", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads((out / "campaign.json").read_text())
    table = result["table"]
    on = next(r for r in table if r["filter"])
    off = next(r for r in table if not r["filter"])
    assert (on["runs"], on["collisions"], on["failed_to_fly"]) == (2, 0, 0)
    assert off["collisions"] == 2
    # The filtered runs see what was asked; their twins a coarse LiDAR (campaign.TWIN_LIDAR).
    assert {r["lidar"] for r in result["runs"] if r["filter"]} == {"32x512"}
    assert {r["lidar"] for r in result["runs"] if not r["filter"]} == {"16x256"}
    throughput = result["throughput"]
    assert (throughput["runs"], throughput["mode"]) == (4, "fast")
    # the filtered runs fly their 8 s; the unfiltered ones stop a second after the collision
    assert 2 * 8.0 <= throughput["flown_s"] < 4 * 8.5
    assert "flight-seconds per second" in proc.stdout
    # each run's log is in its folder; the console has the progress bar and the table
    assert "event=state" not in proc.stderr
    assert all("event=state" in (Path(r["run"]) / "app.log").read_text() for r in result["runs"])


def test_a_coarser_lidar_changes_the_cloud_the_app_maps(tmp_path) -> None:
    from companion.sim.scenario import LidarSpec

    runs = {}
    for label in ("64x1024", "16x256"):
        scenario = _wall(4.0).with_changes(lidar=LidarSpec.parse(label))
        runs[label] = run_fast(scenario, tmp_path / label)
    sizes = {
        label: max(len(c["points_ned_m"]) for c in read_log(s["flight_log"])["/cloud"])
        for label, s in runs.items()
    }
    assert runs["16x256"]["lidar"] == "16x256"
    assert sizes["16x256"] < sizes["64x1024"]  # the decimated scan: fewer 0.4 m cells seen
    # The CPU time by stage: 16x fewer rays cast (a ratio of CPU times, which a busy machine
    # does not skew the way it skews the wall clock).
    cpu = {label: s["cpu_s_by_stage"] for label, s in runs.items()}
    assert cpu["64x1024"]["simulated lidar"] > 4 * cpu["16x256"]["simulated lidar"]
    assert all(v >= 0.0 for c in cpu.values() for v in c.values())


@pytest.mark.flight
def test_the_forest_dive_keeps_eps_through_px4s_actuation_lag_only_when_predicted(tmp_path):
    """The mock's rate loop lags like PX4 SITL's (a 0.05 s dead time, then 0.04 s, motors
    0.05 s): deciding on the state now (the paper's model, ``actuation_lag_s: 0``) lets the
    adversary's dive below eps with the paper's single h1; deciding on the state the command
    will act on keeps eps (core/actuation_delay.py). (With a row per sector the dive keeps
    eps either way: the counterfactual is shown on the barrier it was found with.)"""
    forest = load_scenario("forest").with_changes(duration_s=18.0)
    app = forest.app
    lagged = run_fast(forest, tmp_path / "lag")
    paper_filter = {"cbf": {**app.get("cbf", {}), "sectors": 1, "kappa": 50.0},
                    "filter": {**app.get("filter", {}), "max_rate_rad_s": None}}  # fmt: skip
    unpredicted = run_fast(
        forest.with_changes(
            app={**app, **paper_filter,
                 "px4": {**app.get("px4", {}), "actuation_lag_s": 0.0, "rate_lag_s": 0.0}}
        ),
        tmp_path / "none",
    )  # fmt: skip
    assert lagged["min_distance_m"] >= EPS_M, lagged["min_distance_m"]
    assert not lagged["collision"]
    assert unpredicted["min_distance_m"] < EPS_M


@pytest.mark.flight
def test_the_hallway_with_an_estimate_that_drifts_like_px4s(tmp_path):
    """No collision, and eps kept or the shortfall recorded (a known limit, docs/limits.md): with
    PX4's EKF drift the surfaces the map holds move against the vehicle by the estimate's
    position error, and the velocity flown on is off by a quarter m/s."""
    hallway = load_scenario("hallway")  # all of it: the drift grows over the flight
    drifting = hallway.with_changes(truth=hallway.truth.model_copy(update={"estimator": "sih"}))
    s = run_fast(drifting, tmp_path)
    assert not s["collision"], s["min_distance_m"]
    assert s["final_position_ned_m"][0] > 18.0  # it flew the hallway to its dead end
    if s["min_distance_m"] < EPS_M:
        pytest.xfail(f"known limit: {s['min_distance_m']:.3f} m < eps with PX4-like drift")


@pytest.mark.flight
@pytest.mark.parametrize("speed_m_s", [1.5, 3.0])
def test_the_corner_corridors_end_wall_stops_it_at_up_to_3_m_s(tmp_path, speed_m_s) -> None:
    """A corridor 2.5 m wide with floor and ceiling, flown into its end wall: with the 400
    nearest voxels the wall entered the set too late (a collision at 1.5 m/s); with the
    nearest surface per direction it stops outside eps and near the wall, not creeping."""
    corner = load_scenario("corner")
    scenario = corner.with_changes(
        duration_s=14.0,
        operator=corner.operator.model_copy(update={"velocity_ned_m_s": (speed_m_s, 0.0, 0.0)}),
        app={"operator": {"max_speed_m_s": 3.0, "max_descent_m_s": 1.5}},
    )
    s = run_fast(scenario, tmp_path / "on")
    assert s["verdict"] == "pass", s["void_reasons"]
    assert s["min_distance_m"] >= EPS_M
    assert s["final_position_ned_m"][0] > 13.1 - 1.5  # at the end wall (x = 13.1), not short
    if speed_m_s > 2:
        off = run_fast(scenario, tmp_path / "off", filter_enabled=False)
        assert off["collision"]


@pytest.mark.flight
def test_the_forest_adversary_at_3_m_s_keeps_eps(tmp_path) -> None:
    """The adversary at 3 m/s (descent 1.5 m/s): at the nearest trunk, the ground, then up at
    the canopy, which the OS0 sees only at its blind cone's edge. With the paper's p1 = -2 the
    climb went through the canopy (seed 0) or within 0.25 m of it (seed 1)."""
    forest = load_scenario("forest")
    scenario = forest.with_changes(
        duration_s=30.0,
        operator=forest.operator.model_copy(update={"speed_m_s": 3.0}),
        app={"operator": {"max_speed_m_s": 3.0, "max_descent_m_s": 1.5}},
    )
    s = run_fast(scenario, tmp_path)
    assert s["verdict"] == "pass", (s["verdict"], s["min_distance_m"], s["void_reasons"])
    assert s["min_distance_m"] >= EPS_M


LOW_ROOM = [
    {"type": "plane", "z": 0.0, "size": 40},
    {"type": "plane", "z": -2.1, "size": 40},  # a ceiling 0.8 m above the 1.3 m hover
]


# The mass matters to model (9) only through the hover throttle (drag and wind aside), so the
# two ends of the thrust error: 25% too much (0.4 for 0.5) and 17% too little (0.6).
@pytest.mark.flight
@pytest.mark.parametrize(("mass_factor", "true_hover"), [(1.4, 0.4), (0.7, 0.6)])
def test_an_unknown_vehicle_keeps_eps_from_the_hand_over_on(tmp_path, mass_factor, true_hover):
    """The app believes 2.58 kg and PX4's MPC_THR_HOVER 0.5; the vehicle is 0.7-1.4x as heavy
    and hovers at 0.4 or 0.6 (20% off). Learnt slowly (4 s) the hover throttle let the vehicle
    climb 0.65 m after the hand-over; learnt fast, with the barrier allowing for the error
    that remains, it keeps eps under a ceiling 0.8 m above and settles at the height asked."""
    base = load_scenario("hallway")
    hover = base.with_changes(
        name="low-room", scene=LOW_ROOM, duration_s=10.0, expect_hover_at_end=True,
        operator=base.operator.model_copy(update={"type": "none"}),
        truth=base.truth.model_copy(
            update={"mass_kg": 2.58 * mass_factor, "hover_throttle": true_hover}
        ),
    )  # fmt: skip
    s = run_fast(hover, tmp_path)
    assert s["verdict"] == "pass", (s["verdict"], s["void_reasons"])
    assert s["min_distance_m"] >= EPS_M
    assert s["final_position_ned_m"][2] == pytest.approx(-1.3, abs=0.08)
    # The hand-over starts from the hover PX4 held (its ATTITUDE_TARGET thrust in its takeoff
    # and Hold), not from MPC_THR_HOVER's 0.5.
    control = read_log(s["flight_log"])["/control"]
    first = next(m for m in control if m["state"] == "flying")
    assert first["hover_throttle"] == pytest.approx(true_hover, abs=0.03)


@pytest.mark.flight
def test_a_wall_off_the_grid_is_kept_at_eps_whatever_its_offset(tmp_path) -> None:
    """Issue 12, item 2: a wall's face 0.00-0.20 m off the 0.2 m voxel grid in 0.01 m steps,
    flown at at 3 m/s and held against: the true minimum distance is >= eps - 0.02 m in every
    one, and it does not depend on the offset (kept from voxel centres, the same corridor came
    to 0.31-0.42 m off the grid and 0.55 m on it). Measured: 0.720-0.736 m over the 21. 32x512
    LiDAR: the same map and filter at a third of the cost; the distance kept was the same at
    64x1024 where compared (0.721 m at 0.07 m)."""
    base = _wall(duration_s=6.0)
    kept = {}
    for offset_cm in range(0, 21):
        face_m = 4.0 + offset_cm / 100.0
        wall = {"type": "box", "center": [face_m + 0.2, 0.0, -1.5], "size": [0.4, 6.0, 3.0]}
        scenario = base.with_changes(
            scene=[WALL_AHEAD[0], wall],
            lidar=base.lidar.model_copy(update={"beams": 32, "columns": 512}),
            operator=base.operator.model_copy(update={"velocity_ned_m_s": (3.0, 0.0, 0.0)}),
            app={"operator": {"max_speed_m_s": 3.0, "max_descent_m_s": 1.5}},
        )
        s = run_fast(scenario, tmp_path / f"{offset_cm:02d}")
        assert s["verdict"] == "pass", (offset_cm, s["verdict"], s["void_reasons"])
        assert s["final_position_ned_m"][0] > face_m - 1.5, offset_cm  # it went to the wall
        kept[offset_cm] = s["min_distance_m"]
    assert min(kept.values()) >= EPS_M - 0.02, kept
    assert max(kept.values()) - min(kept.values()) <= 0.05, kept


@pytest.mark.flight
def test_the_flight_is_served_live_to_a_foxglove_client(tmp_path) -> None:
    """``foxglove_live`` from the configuration, as ``companion sim --foxglove-live`` sets it:
    a client that connects during the flight receives its frames and its control records."""
    import threading
    import time

    from companion.bench.foxglove_client import FoxgloveSubscriber
    from companion.sim.processes import free_tcp_port

    port = free_tcp_port()
    scenario = _wall(duration_s=8.0)
    scenario = scenario.with_changes(
        app={**scenario.app, "foxglove_live": {"enabled": True, "port": port}}
    )
    clients: list[FoxgloveSubscriber] = []

    def connect() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                clients.append(FoxgloveSubscriber(f"ws://127.0.0.1:{port}", {"/tf", "/control"}))
                return
            except ConnectionError:
                time.sleep(0.05)

    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    summary = run_fast(scenario, tmp_path)
    thread.join(5)
    assert clients, "no client could connect to the live server"
    client = clients[0]
    client.close()
    assert summary["verdict"] == "pass"
    assert client.received.server_info["capabilities"] == []
    assert client.received.counts.get("/tf", 0) > 50
    assert client.received.counts.get("/control", 0) > 50
