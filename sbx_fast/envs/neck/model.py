"""The tendon-driven elastic neck "David" as an MJCF model: its physical parameters and the XML built from them.

A fixed base, an elastic continuum of stacked segments, and an upper platform (the head mount) on top.
Between two consecutive segments sit stiff but compliant joints: a ball joint (bending about x and y,
torsion about z) and a short axial slide, so that the stack bends, twists and compresses like an elastic
rod.

Four spatial tendons run from the base through guide sites on every segment to the platform, each pulled
by a force actuator (``ctrl`` = tension in N, at most ``max_force``). Opposite tendons bend the neck; all
four pulling together compress it. Tendons 0 and 2 wind a little one way around the axis and tendons 1
and 3 the other way, so that pulling one diagonal pair harder than the other twists the platform: the
four tensions then reach four independent directions of the six-dimensional pose (bend about x, bend
about y, height, twist; the platform's x and y offsets follow the bending).

The defaults make all four of those directions span several times the success tolerance (10 mm and 5
degrees) over the 10..40 N range: tilt about +-50 degrees (standard deviation about 19 degrees over
uniformly drawn tensions), twist about +-30 degrees (13), height about +-4 cm (14 mm), lateral travel about
+-6 cm. An earlier, stiffer version moved the height by only 6 mm and the twist by only 4 degrees (standard
deviations), inside the tolerance whatever the tensions: reaching a pose was then a two-dimensional
problem that a random walk of the tensions solved in half of the episodes. The axial slides are preloaded
(``axial_preload``: their springs are at rest length under that total tension) so that a softer axial
spring does not collapse the neck under the mid-range tensions.

Four more passive spatial tendons, straight and farther out, are length sensors (as the real robot's
string encoders).

The fastest modes of a stiff continuum are far above the 30 Hz control band; joint armature sets them at
about 100 rad/s so that the physics step integrates them stably, and damping makes the neck settle
within a few control steps, as the real elastic continuum does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbx_fast.envs.robot_task import ControlTiming

__all__ = ["NeckConfig", "make_xml"]


@dataclass(frozen=True)
class NeckConfig(ControlTiming):
    """
    Physical parameters of the tendon-driven neck (SI units, angles in radians).

    :param n_segments: number of elastic joint groups between the base and the platform (the platform is
        the last segment)
    :param segment_length: height of each segment (m)
    :param bend_stiffness: stiffness of each segment's ball joint, in bending and torsion alike (Nm/rad)
    :param axial_stiffness: stiffness of each axial slide (N/m)
    :param bend_damping: damping of each ball joint (Nms/rad)
    :param axial_damping: damping of each axial slide (Ns/m)
    :param rotational_armature: armature of the ball joints (kg m^2)
    :param axial_armature: armature of the slides (kg)
    :param segment_mass: mass of each intermediate segment (kg)
    :param platform_mass: mass of the platform and what it carries (kg)
    :param tendon_radius: distance of the actuated tendons from the axis (m)
    :param tendon_twist: angle each actuated tendon winds around the axis per segment (rad), with
        alternating sense for neighbouring tendons; the winding is centred on the tendon's nominal angle
    :param sensor_radius: distance of the sensing tendons from the axis (m)
    :param tendon_frictionloss: dry friction of each actuated tendon in its guides (N); 0 adds no
        constraint rows
    :param axial_preload: total tendon tension (N) under which the axial slides are at their rest length
        (the slides' spring reference is ``axial_preload / axial_stiffness``); at mid-range tensions (4 x
        25 N) the segments then keep their nominal length
    :param min_force: lowest tension of each tendon (N); a tendon that goes slack is useless
    :param max_force: highest tension of each tendon (N)
    :param control_frequency: policy steps per second (Hz)
    :param n_substeps: physics steps per control step; the timestep is exactly ``1 / (f * n_substeps)``
    """

    n_segments: int = 4
    segment_length: float = 0.03
    bend_stiffness: float = 4.0
    axial_stiffness: float = 3000.0
    bend_damping: float = 0.3
    axial_damping: float = 150.0
    rotational_armature: float = 1e-3
    axial_armature: float = 2.0
    segment_mass: float = 0.03
    platform_mass: float = 0.3
    tendon_radius: float = 0.035
    tendon_twist: float = 0.6
    sensor_radius: float = 0.045
    tendon_frictionloss: float = 0.0
    axial_preload: float = 100.0
    min_force: float = 10.0
    max_force: float = 40.0
    control_frequency: float = 30.0
    n_substeps: int = 5

    def __post_init__(self) -> None:
        if int(self.n_segments) != self.n_segments or self.n_segments < 2:
            raise ValueError(f"NeckConfig.n_segments must be an integer >= 2, got {self.n_segments}")
        self._check_substeps()
        if not 0 <= self.min_force < self.max_force:
            raise ValueError(f"NeckConfig needs 0 <= min_force < max_force, got {self.min_force}, {self.max_force}")


TENDON_ANGLES = np.deg2rad([0.0, 90.0, 180.0, 270.0])
SENSOR_ANGLES = np.deg2rad([45.0, 135.0, 225.0, 315.0])
DISC_RADIUS = 0.05
# the body that only carries a segment's ball joint weighs next to nothing
HELPER_INERTIAL = '<inertial pos="0 0 0" mass="1e-4" diaginertia="1e-9 1e-9 1e-9"/>'


def _site(name: str, radius: float, angle: float, z: float = 0.0) -> str:
    return f'<site name="{name}" pos="{radius * np.cos(angle):.6f} {radius * np.sin(angle):.6f} {z:.6f}" size="0.003"/>'


def make_xml(config: NeckConfig) -> str:
    """
    Build the MJCF text of the tendon-driven neck.

    :param config: the physical parameters
    :return: the XML, loadable with ``mujoco.MjModel.from_xml_string``
    """
    c = config
    n = c.n_segments

    def sites(level: int) -> str:
        out = []
        for i, angle in enumerate(TENDON_ANGLES):
            sense = 1.0 if i % 2 == 0 else -1.0
            # the winding is centred on the tendon's nominal angle, so that it pulls toward that side on average
            out.append(_site(f"t{i}_{level}", c.tendon_radius, angle + sense * c.tendon_twist * (level - n / 2)))
        for i, angle in enumerate(SENSOR_ANGLES):
            out.append(_site(f"s{i}_{level}", c.sensor_radius, angle))
        return "\n".join(out)

    # nest the segments: segment k is a child of segment k-1; the last one is the platform
    body = ""
    for level in range(n, 0, -1):
        platform = level == n
        mass = c.platform_mass if platform else c.segment_mass
        radius = DISC_RADIUS * (1.2 if platform else 1.0)
        name = "platform" if platform else f"segment{level}"
        extra = '<site name="platform" pos="0 0 0" size="0.006"/>' if platform else ""
        # Two bodies per segment, one joint each: a ball joint (bending about x and y, and torsion; a ball
        # joint's spring is isotropic, as an elastic rod's bending and torsional stiffness nearly are) and an
        # axial slide. MJX compiles a body with several joints, or a deep chain of bodies, very slowly.
        body = f"""
<body name="{name}_bend" pos="0 0 {c.segment_length}">
  <joint name="bend{level}" type="ball" stiffness="{c.bend_stiffness}" damping="{c.bend_damping}"
         armature="{c.rotational_armature}"/>
  {HELPER_INERTIAL}
  <body name="{name}">
    <joint name="axial{level}" type="slide" axis="0 0 1" stiffness="{c.axial_stiffness}" damping="{c.axial_damping}"
           springref="{c.axial_preload / c.axial_stiffness:.9g}"
           armature="{c.axial_armature}"/>
    <geom type="cylinder" size="{radius} 0.003" mass="{mass}" rgba="{"0.8 0.5 0.2 1" if platform else "0.5 0.55 0.6 1"}"/>
    {extra}
    {sites(level)}
    {body}
  </body>
</body>"""

    def tendon(name: str, prefix: str, extra: str = "") -> str:
        path = "\n".join(f'      <site site="{prefix}_{level}"/>' for level in range(n + 1))
        return f'    <spatial name="{name}" width="0.002" {extra}>\n{path}\n    </spatial>'

    friction = f'frictionloss="{c.tendon_frictionloss}"' if c.tendon_frictionloss > 0 else ""
    tendons = [tendon(f"tendon{i}", f"t{i}", f'{friction} rgba="0.9 0.2 0.2 1"') for i in range(4)]
    tendons += [tendon(f"sensor{i}", f"s{i}", 'rgba="0.2 0.6 0.9 1"') for i in range(4)]
    actuators = "\n".join(
        f'    <general name="tendon{i}" tendon="tendon{i}" gainprm="-1" ctrllimited="true" '
        f'ctrlrange="{c.min_force} {c.max_force}"/>'
        for i in range(4)
    )
    return f"""
<mujoco model="tendon_neck">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{c.timestep:.17g}" integrator="Euler"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <light pos="0 -0.5 1" dir="0 0.5 -1" directional="true"/>
    <camera name="side" pos="0.35 -0.35 0.2" xyaxes="0.707 0.707 0 -0.2 0.2 0.96"/>
    <geom name="base" type="cylinder" size="{DISC_RADIUS * 1.2} 0.005" pos="0 0 -0.005" rgba="0.3 0.3 0.3 1"/>
    {sites(0)}
    {body}
  </worldbody>
  <tendon>
{chr(10).join(tendons)}
  </tendon>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""
