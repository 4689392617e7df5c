"""The Khepera as a dm_control composer Entity (the MJCF lives in models/khepera.xml)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from dm_control import composer, mjcf

from .paths import model_path
from .sensors import FAN_DEG, N_SENSORS, ray_name

#: Wheel encoder: one pulse is 1/12 mm of rim travel (reference khepera.md); speeds are in
#: pulses per SPEED_PERIOD. Properties of the Khepera's firmware, not of the MJCF geometry.
PULSES_PER_M = 12000.0
SPEED_PERIOD = 0.010  # s


@dataclass(frozen=True)
class KheperaDims:
    """The robot's dimensions (m), as compiled from models/khepera.xml."""

    body_radius: float  # chassis cylinder
    body_height: float  # chassis cylinder, full height
    wheel_radius: float  # rolling radius: the wheel ellipsoid's semi-axis along x
    wheel_half_width: float  # the wheel ellipsoid's semi-axis along the axle
    wheel_y: float  # lateral offset of the left wheel's centre (the right one at -wheel_y)
    axle: float  # wheel separation, centre to centre
    sites: dict[str, tuple[float, float, float]]  # sensor site (ir0.., ls0..) -> body-frame pos


@lru_cache(maxsize=1)
def dimensions() -> KheperaDims:
    """The Khepera's dimensions read from its compiled model (once per process), so that no
    Python copy of them can drift from the MJCF."""
    m = mujoco.MjModel.from_xml_path(str(model_path("khepera.xml")))
    chassis, wheel = m.geom("chassis"), m.geom("wheel_left")
    left, right = m.body("wheel_left").pos, m.body("wheel_right").pos
    sites = {m.site(i).name: tuple(float(v) for v in m.site(i).pos) for i in range(m.nsite)
             if m.site(i).name[:2] in ("ir", "ls")}
    return KheperaDims(body_radius=float(chassis.size[0]), body_height=2 * float(chassis.size[1]),
                       wheel_radius=float(wheel.size[0]), wheel_half_width=float(wheel.size[1]),
                       wheel_y=float(left[1]), axle=float(left[1] - right[1]), sites=sites)


class Khepera(composer.Entity):
    """Body, wheels, sensor sites and wheel servos of one Khepera I."""

    def _build(self, name: str = "khepera",  # type: ignore[override]
               fan_deg: np.ndarray = FAN_DEG) -> None:
        self._mjcf_root = mjcf.from_path(str(model_path("khepera.xml")))
        self._mjcf_root.model = name
        # The standalone file carries a free joint, global options and the `home` keyframe so
        # that it loads and simulates on its own; in an arena the attachment frame gets the free
        # joint, the arena owns the options and the episode computes the start pose.
        self._mjcf_root.find("joint", "root").remove()
        self._mjcf_root.find("key", "home").remove()
        self._mjcf_root.option.timestep = None
        self._mjcf_root.option.integrator = None
        self._add_proximity_rays(fan_deg)

    def _add_proximity_rays(self, fan_deg: np.ndarray) -> None:
        """One rangefinder per ray of each IR sensor (PyMJCF has no <replicate>); the ray
        angles about the optical axis depend on robot.ir_model (`sensors.ir_fan`).

        Each ray site sits at its sensor site with its +z axis along the ray (rangefinders
        cast along +z); group 4 keeps them out of the default view.
        """
        chassis = self._mjcf_root.find("body", "khepera")
        for s in range(N_SENSORS):
            site = self._mjcf_root.find("site", f"ir{s}")
            heading = float(site.euler[2])
            for k, phi in enumerate(fan_deg):
                psi = np.radians(heading + phi)
                name = ray_name("", s, k)
                chassis.add("site", name=name, pos=site.pos, group=4, size=[0.0005],
                            zaxis=[float(np.cos(psi)), float(np.sin(psi)), 0.0])
                self._mjcf_root.sensor.add("rangefinder", name=name, site=name)

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @property
    def actuators(self) -> list:
        return self._mjcf_root.find_all("actuator")
