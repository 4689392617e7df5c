"""The MJCF and the Python that uses it: robot dimensions (read from the compiled model by
`ens3_mj.robot.dimensions`, and no literal copy of them left in the package), the one timestep,
the `home` keyframe and the visual/collision classes."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
import yaml

from ens3_mj import calibrate
from ens3_mj.analysis import SPEED_UNIT
from ens3_mj.config import RobotSpec, load_spec
from ens3_mj.episode import Episode
from ens3_mj.evaluation.engine import compile_model
from ens3_mj.paths import model_path, tasks_dir
from ens3_mj.robot import PULSES_PER_M, SPEED_PERIOD, dimensions
from ens3_mj.transfer.__main__ import AXLE_MM, MM_PER_PULSE

ROBOT_GEOMS = ["chassis", "top_plate", "support_front", "support_rear", "nose", "wheel_left",
               "wheel_right"]
VISUAL = {"top_plate", "nose"}


@pytest.fixture(scope="module")
def robot() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(model_path("khepera.xml")))


@pytest.fixture(scope="module")
def episode() -> Episode:
    spec = load_spec("obstacle")
    return Episode(spec, compile_model(spec))


def test_python_dimensions_match_compiled_model(robot):
    dims = dimensions()
    assert dims.body_radius == robot.geom("chassis").size[0]
    assert dims.body_height == 2 * robot.geom("chassis").size[1]
    left, right = robot.body("wheel_left").pos, robot.body("wheel_right").pos
    assert dims.wheel_y == left[1] == -right[1]
    assert dims.axle == left[1] - right[1]
    assert AXLE_MM / 1000.0 == dims.axle
    radius = robot.geom("wheel_left").size[0]  # ellipsoid semi-axis along x: the rolling radius
    assert dims.wheel_radius == radius and dims.wheel_half_width == robot.geom("wheel_left").size[1]
    assert robot.geom("wheel_right").size[0] == radius and left[2] == right[2] == radius
    for name, pos in dims.sites.items():
        np.testing.assert_array_equal(robot.site(name).pos, pos)
    assert sorted(dims.sites) == sorted([f"ir{i}" for i in range(8)] + [f"ls{i}" for i in range(8)])
    assert (calibrate.SENSOR_X, calibrate.SENSOR_Y) == tuple(robot.site("ir2").pos[:2])
    assert calibrate.LS_Z == robot.site("ls2").pos[2]
    # the servo's gear turns Khepera speed units (one pulse of 1/12 mm per 10 ms) into rad/s of
    # wheel speed: gear = units per rad/s = radius / rim speed of one unit
    assert MM_PER_PULSE == 1000.0 / PULSES_PER_M == 1.0 / 12.0
    assert MM_PER_PULSE / 1000.0 / SPEED_PERIOD == pytest.approx(SPEED_UNIT, rel=1e-12)
    for i in range(robot.nu):
        assert robot.actuator_gear[i, 0] == pytest.approx(radius / SPEED_UNIT, rel=1e-12)


def test_odometry_counts_pulses_of_the_model_wheel(episode):
    """Episode's encoders: one wheel turn is 2 pi r of rim travel, in 1/12 mm pulses."""
    m = episode.model
    radius = float(m.geom("khepera/wheel_left").size[0])
    assert episode.wheel_radius == radius == dimensions().wheel_radius
    data = mujoco.MjData(m)
    turns = np.array([3.0, -2.0])
    data.qpos[episode.wheel_qpos] = 2 * np.pi * turns
    pulses = 2 * np.pi * turns * radius / (MM_PER_PULSE / 1000.0)
    assert episode.odometry(data) == tuple(int(round(p)) for p in pulses)


def test_one_timestep_everywhere(robot):
    """One source, tasks/_defaults.yaml: the arena has no timestep of its own (the task sets
    the config's), RobotSpec reads the YAML's, and the standalone robot file keeps the same."""
    arena = ET.parse(model_path("arena.xml")).getroot().find("option")
    assert arena.get("timestep") is None
    defaults = yaml.safe_load((tasks_dir() / "_defaults.yaml").read_text())
    dt = defaults["robot"]["physics_timestep"]
    assert RobotSpec().physics_timestep == dt == robot.opt.timestep
    spec = load_spec("obstacle")
    assert compile_model(spec).opt.timestep == spec.robot.physics_timestep == dt
    # a task with another timestep compiles with it (nothing else holds a copy)
    other = load_spec("obstacle", ["robot.physics_timestep=0.01"])
    assert compile_model(other).opt.timestep == 0.01


def test_home_keyframe_is_the_computed_rest_pose(robot, episode):
    home = robot.key("home")
    assert home.qpos[2] == pytest.approx(episode.rest_z, abs=1e-6)
    np.testing.assert_array_equal(home.qpos[[0, 1, 3, 4, 5, 6, 7, 8]], [0, 0, 1, 0, 0, 0, 0, 0])
    # standing from `home` on the scene's floor, the robot stays put
    scene = mujoco.MjModel.from_xml_path(str(model_path("scene.xml")))
    data = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, data, scene.key("home").id)
    mujoco.mj_step(scene, data, 50)
    assert abs(data.qpos[2] - home.qpos[2]) < 2e-5 and np.hypot(*data.qpos[:2]) < 1e-5
    # in an arena the episode computes the start pose: no keyframe comes along
    assert episode.model.nkey == 0


def test_visual_geoms_never_collide_and_colours_are_materials(robot):
    for name in ROBOT_GEOMS:
        g = robot.geom(name)
        touches = (g.contype[0], g.conaffinity[0]) != (0, 0)
        assert touches == (name not in VISUAL), name
        assert g.matid[0] >= 0, f"{name} has no material"
    root = ET.parse(model_path("khepera.xml")).getroot()
    inline = [e.get("name") or e.tag for e in root.iter() if e.tag in ("geom", "site")
              and e.get("rgba") is not None]
    assert inline == []


#: The robot's dimensions in metres (and the axle in mm): a Python literal equal to one of them
#: is a copy of the MJCF that can drift; read them from `ens3_mj.robot.dimensions()` instead.
#: (The wheel's 1.5 mm half-width is left out: 0.0015 m is also a line width in the drawings.)
DIMENSION_LITERALS = {0.0275, 0.0075, 0.026, 0.052, 52.0, 0.027, 0.0144, 0.0145}


def test_no_python_copy_of_the_robot_dimensions():
    """Scan the package's code (comments and strings aside) for a literal robot dimension."""
    import io
    import tokenize
    from pathlib import Path

    import ens3_mj

    found = []
    for path in sorted(Path(ens3_mj.__file__).parent.rglob("*.py")):
        for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
            if tok.type != tokenize.NUMBER:
                continue
            try:
                value = float(tok.string.replace("_", ""))
            except ValueError:  # hex, complex
                continue
            if value in DIMENSION_LITERALS:
                found.append(f"{path.name}:{tok.start[0]}: {tok.string}")
    assert found == []
