"""Worlds nobody tuned: procedurally generated scenarios for the campaign.

``generate_world(seed)`` draws one scenario: a kind of place, its geometry, an operator, wind,
and a vehicle the app does not know, all from ``numpy``'s seeded generator, so that a draw is
its seed (and its parameters are written whole into ``campaign.json``). The kinds:

- ``room``: walls 0.2 m thick, a ceiling 2.2-3.5 m high, a door and a window cut in the walls,
  up to three pillars;
- ``corridor``: 1.8-3 m wide, floor and ceiling, two or three straight legs joined by turns,
  ending in a dead end;
- ``forest``: trunks of random density (some leaning), optional canopy slabs above;
- ``poles``: an open floor with thin poles (2-5 cm) and 1 cm wires strung across, a few boxes.

Nothing is aligned to the 0.2 m voxel grid: every world is turned by a random yaw about the
start and shifted by a random offset, and sizes are continuous. Operators are ``constant``
(along the corridor, at a wall, or anywhere) or ``adversarial``, at up to ``max_speed_m_s``;
wind up to ``max_wind_m_s`` with gusts; the true mass 0.7-1.4x what the app believes and the
hover throttle within 20% of PX4's. The start must be clear of every surface by
``start_clearance_m`` (drawn again until it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scenario import Scenario, ScenarioError, check_start_clear, start_point_ned
from .scene import Scene, yaw_matrix

KINDS = ("room", "corridor", "forest", "poles")


@dataclass(frozen=True)
class WorldParams:
    max_speed_m_s: float = 3.0
    max_descent_m_s: float = 1.5
    max_wind_m_s: float = 3.0
    mass_factor: tuple[float, float] = (0.7, 1.4)
    hover_throttle: tuple[float, float] = (0.4, 0.6)  # the app believes 0.5 (MPC_THR_HOVER)
    start_clearance_m: float = 0.8
    duration_s: tuple[float, float] = (20.0, 30.0)
    altitude_m: tuple[float, float] = (1.0, 1.6)


def _box(center, size, yaw_deg=0.0) -> dict:
    return {
        "type": "box",
        "center": [float(c) for c in center],
        "size": [float(s) for s in size],
        "yaw_deg": float(yaw_deg),
    }


def _wall_with_openings(x0, x1, y, height, thick, openings) -> list[dict]:
    """A wall along x from x0 to x1 at y, with openings ``(x_start, x_end, z_low, z_high)``
    (heights above the floor): the solid parts as boxes."""
    parts, x = [], x0
    for a, b, lo, hi in sorted(openings):
        if a > x:
            parts.append(_box(((x + a) / 2, y, -height / 2), (a - x, thick, height)))
        if lo > 0.0:
            parts.append(_box(((a + b) / 2, y, -lo / 2), (b - a, thick, lo)))
        if hi < height:
            parts.append(_box(((a + b) / 2, y, -(hi + height) / 2), (b - a, thick, height - hi)))
        x = b
    if x1 > x:
        parts.append(_box(((x + x1) / 2, y, -height / 2), (x1 - x, thick, height)))
    return parts


def _room(rng: np.random.Generator) -> tuple[list[dict], dict]:
    w, d, h = rng.uniform(4.0, 10.0), rng.uniform(4.0, 10.0), rng.uniform(2.2, 3.5)
    t = 0.2
    door_x = rng.uniform(-w / 2 + 0.5, w / 2 - 1.5)
    win_x = rng.uniform(-w / 2 + 0.5, w / 2 - 1.7)
    objects = [{"type": "plane", "z": -h, "size": 60.0}]  # the ceiling, h above the floor
    objects += _wall_with_openings(-w / 2, w / 2, -d / 2, h, t, [(door_x, door_x + 1.0, 0.0, 2.0)])
    objects += _wall_with_openings(-w / 2, w / 2, d / 2, h, t, [(win_x, win_x + 1.2, 0.9, 2.0)])
    objects.append(_box((-w / 2 - t / 2, 0.0, -h / 2), (t, d + 2 * t, h)))
    objects.append(_box((w / 2 + t / 2, 0.0, -h / 2), (t, d + 2 * t, h)))
    for _ in range(int(rng.integers(0, 4))):
        px, py = rng.uniform(-w / 2 + 1.0, w / 2 - 1.0), rng.uniform(-d / 2 + 1.0, d / 2 - 1.0)
        if rng.uniform() < 0.5:
            objects.append(
                {
                    "type": "cylinder",
                    "center": [float(px), float(py), -h / 2],
                    "radius": float(rng.uniform(0.1, 0.35)),
                    "height": float(h),
                }
            )
        else:
            s = rng.uniform(0.3, 0.8)
            objects.append(_box((px, py, -h / 2), (s, s, h), rng.uniform(0, 90)))
    return objects, {"half_extent": (w / 2 - 0.7, d / 2 - 0.7), "ceiling_m": h}


def _corridor(rng: np.random.Generator) -> tuple[list[dict], dict]:
    width, h, t = rng.uniform(1.8, 3.0), rng.uniform(2.2, 3.0), 0.2
    legs = int(rng.integers(2, 4))
    turns = [float(rng.choice([-1.0, 1.0])) for _ in range(legs - 1)]  # +1: to the left
    lengths = rng.uniform(5.0, 12.0, legs)
    start_back = 1.5
    objects: list[dict] = [{"type": "plane", "z": -h, "size": 80.0}]  # the ceiling
    heading, corner = 0.0, np.zeros(2)
    outer = width / 2 + t  # past the centreline corner to the outside of the walls
    for k in range(legs):
        length = float(lengths[k])
        direction = np.array([math.cos(heading), math.sin(heading)])
        normal = np.array([-direction[1], direction[0]])
        for side in (-1.0, 1.0):
            # Along the leg from its corner: the inner side of a turn stops short of the
            # opening (the next leg's, or the last one's); the outer side closes the corner.
            s0 = -start_back if k == 0 else width / 2 if side == turns[k - 1] else -outer
            if k == legs - 1:
                s1 = length + outer
            else:
                s1 = length - width / 2 if side == turns[k] else length + outer
            centre = corner + direction * (s0 + s1) / 2 + normal * side * (width / 2 + t / 2)
            objects.append(
                _box((centre[0], centre[1], -h / 2), (s1 - s0, t, h), math.degrees(heading))
            )
        if k == 0:  # closed behind the start
            back = corner - direction * (start_back + t / 2)
            objects.append(
                _box((back[0], back[1], -h / 2), (t, width + 2 * t, h), math.degrees(heading))
            )
        corner = corner + direction * length
        if k == legs - 1:  # the dead end
            end = corner + direction * (width / 2 + t / 2)
            objects.append(
                _box((end[0], end[1], -h / 2), (t, width + 2 * t, h), math.degrees(heading))
            )
        else:
            heading += turns[k] * math.pi / 2
    return objects, {"ceiling_m": h, "width_m": width}


def _forest(rng: np.random.Generator) -> tuple[list[dict], dict]:
    density = rng.uniform(0.02, 0.15)  # trunks per square metre
    half = 12.0
    n = int(density * (2 * half) ** 2)
    objects: list[dict] = []
    for _ in range(n):
        px, py = rng.uniform(-half, half, 2)
        r = rng.uniform(0.08, 0.4)
        height = rng.uniform(3.0, 8.0)
        lean = rng.uniform(0.0, math.radians(15.0)) if rng.uniform() < 0.3 else 0.0
        az = rng.uniform(0, 2 * math.pi)
        axis = [math.sin(lean) * math.cos(az), math.sin(lean) * math.sin(az), math.cos(lean)]
        objects.append(
            {
                "type": "cylinder",
                "center": [float(px), float(py), -height / 2],
                "radius": float(r),
                "height": float(height),
                "axis": axis,
            }
        )
    ceiling = None
    if rng.uniform() < 0.5:
        ceiling = rng.uniform(3.0, 6.0)
        for _ in range(int(rng.integers(3, 10))):
            px, py = rng.uniform(-half, half, 2)
            s = rng.uniform(1.0, 4.0)
            objects.append(_box((px, py, -ceiling - 0.2), (s, s, 0.4), rng.uniform(0, 90)))
    return objects, {"half_extent": (half - 2.0, half - 2.0), "ceiling_m": ceiling}


def _poles(rng: np.random.Generator) -> tuple[list[dict], dict]:
    half = 8.0
    objects: list[dict] = []
    for _ in range(int(rng.integers(4, 15))):
        px, py = rng.uniform(-half, half, 2)
        height = rng.uniform(2.0, 5.0)
        objects.append(
            {
                "type": "cylinder",
                "center": [float(px), float(py), -height / 2],
                "radius": float(rng.uniform(0.02, 0.05)),
                "height": float(height),
            }
        )
    for _ in range(int(rng.integers(2, 6))):
        az = rng.uniform(0, math.pi)
        px, py = rng.uniform(-half / 2, half / 2, 2)
        objects.append(
            {
                "type": "capsule",
                "center": [float(px), float(py), float(-rng.uniform(0.8, 2.5))],
                "radius": 0.005,
                "length": float(rng.uniform(6.0, 16.0)),
                "axis": [math.cos(az), math.sin(az), 0.0],
            }
        )
    for _ in range(int(rng.integers(0, 4))):
        px, py = rng.uniform(-half, half, 2)
        s = rng.uniform(0.4, 1.5, 3)
        objects.append(_box((px, py, -s[2] / 2), s, rng.uniform(0, 90)))
    return objects, {"half_extent": (half - 1.0, half - 1.0), "ceiling_m": None}


_BUILDERS = {"room": _room, "corridor": _corridor, "forest": _forest, "poles": _poles}


def _turned(objects: list[dict], yaw_rad: float, offset: np.ndarray) -> list[dict]:
    """Every object turned by ``yaw_rad`` about the origin and shifted by ``offset`` (NED)."""
    R = yaw_matrix(yaw_rad)
    out = []
    for obj in objects:
        o = dict(obj)
        if "center" in o:
            o["center"] = [float(v) for v in R @ np.asarray(o["center"]) + offset]
        if o["type"] == "box":
            o["yaw_deg"] = float(o.get("yaw_deg", 0.0) + math.degrees(yaw_rad))
        if "axis" in o:
            o["axis"] = [float(v) for v in R @ np.asarray(o["axis"], dtype=float)]
        if o["type"] == "plane":
            o["z"] = float(o["z"] + offset[2])
        out.append(o)
    return out


def _aimed(
    scenario: Scenario, objects: list[dict], scene: Scene, rng: np.random.Generator
) -> Scenario:
    """A constant operator turned, at its own horizontal speed and level, straight at an
    object it reaches in 60% of the flight (a trunk, pole, pillar or box spanning its height):
    in a sparse forest or among poles a heading drawn at random flew clear, and a run whose
    unfiltered twin is not dangerous tests nothing (8 of 100). Unchanged if none is."""
    velocity = np.asarray(scenario.operator.velocity_ned_m_s, dtype=float)
    speed = float(np.hypot(velocity[0], velocity[1]))
    start = start_point_ned(scenario)
    reach = 0.6 * speed * scenario.duration_s
    headings = []
    for obj in objects:
        if obj["type"] not in ("cylinder", "box"):
            continue
        half_height = (obj["height"] if obj["type"] == "cylinder" else obj["size"][2]) / 2
        centre = np.asarray(obj["center"], dtype=float)
        if abs(start[2] - centre[2]) > half_height - 0.3:
            continue  # the flight's level passes over or under it
        towards = np.array([centre[0] - start[0], centre[1] - start[1], 0.0])
        distance = float(np.linalg.norm(towards))
        if distance < 1e-6:
            continue
        hit = scene.cast(start[None, :], (towards / distance)[None, :])[0]
        if hit <= min(reach, distance + 0.5):
            headings.append(math.atan2(towards[1], towards[0]))
    if not headings:
        return scenario
    heading = headings[int(rng.integers(len(headings)))]
    aimed = (speed * math.cos(heading), speed * math.sin(heading), 0.0)
    return scenario.with_changes(
        operator=scenario.operator.model_copy(update={"velocity_ned_m_s": aimed})
    )


def world_seeds(campaign_seed: int, count: int) -> list[int]:
    """The seeds of a campaign's ``count`` worlds (distinct campaigns, distinct worlds)."""
    return [campaign_seed * 1_000_000 + i for i in range(count)]


def generate_world(
    seed: int, params: WorldParams | None = None, kind: str | None = None
) -> Scenario:
    """One world, its operator, wind and vehicle, drawn from ``seed``."""
    p = params or WorldParams()
    rng = np.random.default_rng(seed)
    kind = kind or str(rng.choice(KINDS))
    # A layout with no clear start (a room too full) is drawn again from the same stream:
    # the world is still the seed's alone.
    for _layout in range(20):
        objects, info = _BUILDERS[kind](rng)
        ceiling = info.get("ceiling_m")
        lo, hi = p.altitude_m
        if ceiling is not None:
            hi = min(hi, ceiling - 0.8)
        altitude = float(rng.uniform(lo, max(lo, hi)))
        yaw = float(rng.uniform(0, 2 * math.pi))
        offset = np.array([*rng.uniform(-0.1, 0.1, 2), 0.0])  # off the grid, whatever the yaw
        scene = [{"type": "plane", "z": 0.0, "size": 80.0}, *_turned(objects, yaw, offset)]
        c, s = math.cos(yaw), math.sin(yaw)
        speed = float(rng.uniform(0.5, p.max_speed_m_s))
        if kind == "corridor":
            heading = yaw
            op = {"type": "constant", "velocity_ned_m_s": [speed * c, speed * s, 0.0]}
        elif rng.uniform() < 0.5:
            heading = float(rng.uniform(0, 2 * math.pi))
            climb = float(rng.uniform(-0.3, 0.3)) * speed
            op = {
                "type": "constant",
                "velocity_ned_m_s": [speed * math.cos(heading), speed * math.sin(heading), climb],
            }
        else:
            op = {
                "type": "adversarial",
                "speed_m_s": float(rng.uniform(1.0, p.max_speed_m_s)),
                "switch_s": float(rng.uniform(4.0, 8.0)),
            }
        wind_speed, wind_dir = rng.uniform(0.0, p.max_wind_m_s), rng.uniform(0, 2 * math.pi)
        base = {
            "name": f"{kind}-{seed}",
            "description": f"generated {kind} (seed {seed})",
            "duration_s": float(rng.uniform(*p.duration_s)),
            "altitude_m": altitude,
            "operator": op,
            "wind_ned_m_s": [wind_speed * math.cos(wind_dir), wind_speed * math.sin(wind_dir), 0.0],
            "gust_std_m_s": float(rng.uniform(0.0, 0.5)),
            "truth": {
                "mass_kg": 2.58 * float(rng.uniform(*p.mass_factor)),
                "hover_throttle": float(rng.uniform(*p.hover_throttle)),
            },
            "scene": scene,
            "app": {
                "operator": {"max_speed_m_s": p.max_speed_m_s, "max_descent_m_s": p.max_descent_m_s}
            },
            "seed": int(seed),
        }
        built = Scene(scene, threads=1)
        half = info.get("half_extent")
        for _ in range(200):
            if kind == "corridor":
                ne = offset[:2]
            else:
                local = rng.uniform(-1, 1, 2) * np.asarray(half)
                ne = (
                    np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])
                    + offset[:2]
                )
            scenario = Scenario.model_validate(
                {
                    **base,
                    "start": {
                        "north_east_m": [float(ne[0]), float(ne[1])],
                        "yaw_deg": float(rng.uniform(-180, 180)),
                    },
                }
            )
            try:
                check_start_clear(scenario, built, p.start_clearance_m)
            except ScenarioError:
                continue
            if op["type"] == "constant" and kind in ("forest", "poles"):  # open ground
                scenario = _aimed(scenario, scene, built, np.random.default_rng([seed, 1]))
            return scenario
    raise ScenarioError(
        f"world {seed} ({kind}): no start with {p.start_clearance_m} m clearance in 20 layouts"
    )
