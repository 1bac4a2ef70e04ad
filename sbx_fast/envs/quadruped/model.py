"""The elastic quadruped "bert" as an MJCF model: its physical parameters and the XML built from them.

Bert is a cat-sized quadruped (about 3.1 kg) whose eight joints (a hip and a knee per leg, all bending in
the sagittal plane) are driven through series elastic actuators: a position-controlled servo at angle
``theta`` drives the joint ``q`` through a torsional spring, ``tau = k (theta - q)``.

How the series elastic actuator is modelled (one MuJoCo actuator per joint):

- ``dyntype="integrator"``: the actuator's activation ``act`` is the motor angle ``theta`` and
  ``ctrl`` is the motor's angular velocity, ``d theta / dt = ctrl``. The servo's own position loop is far
  stiffer than the spring, so the motor is kinematic: it turns at the speed it is told, and
  ``ctrlrange = [-v_max, v_max]`` is the motor speed cap, enforced by MuJoCo (and MJX) itself.
- ``gainprm = k``, ``biastype="affine"``, ``biasprm = (0, -k, 0)``: the force MuJoCo applies is
  ``k * act - k * q = k (theta - q)``, the spring torque. Spring stiffness is then a model parameter that
  can differ per world under ``jax.vmap`` (domain randomization).
- The motor angle is part of the physics state (``data.act``), saved and restored with it.

The env turns the policy's desired motor position into a velocity command within the cap (see
``task.motor_velocity_command``). Joint damping, friction loss and armature stand for the output-side
bearings and the spring's own losses; without them a standing robot rings on its springs forever.

Only the contacts that matter are generated (for speed, in MJX especially): the four feet and the trunk
against the floor. Legs never collide with each other or with the trunk.

Where each number comes from (thesis: Raffin 2025, sections 2.3.2, 6.1.3, 6.2.5 and 6.4.1; "assumed": not
stated there, chosen as said):

=====================  =====================  ===============================================================
parameter              value                  source
=====================  =====================  ===============================================================
spring stiffness k     2.75 Nm/rad            thesis 2.3.2 (bert); 3.1 for norbert (6.4.1)
total mass             3.1 kg                 thesis 2.3.2; norbert +1.4 kg (6.4.1: a 400 g battery, a 1 kg arm)
segment lengths        0.08 m                 thesis 2.3.2 ("two segments of equal length of about 8 cm")
motor speed cap        4 rad/s                thesis 6.2.5 (the safety cap of the real experiments)
control frequency      60 Hz                  thesis 6.1.3 (simulated at 60 Hz; trained at 30 Hz on hardware)
motor torque limit     1.5 Nm                 assumed: the thesis says only "low torque output, a very high
                                              gear ratio (1:325)"; 1.5 Nm is the stall torque of hobby servos
                                              of that class (a 258:1 Dynamixel XL430 stalls at 1.4-1.5 Nm)
joint ranges           hip -0.7..1.7 rad,     assumed: 0.4 rad of spring travel beyond the motor range
                       knee -2.2..0 rad       (the thesis: bert "can be pushed into joint limits without motor
                       (front; hind mirror)   movement"), the knee stopping at the straight leg
norbert payload CoM    (0.03, 0.01, 0.06) m   assumed: the battery in the trunk and the 1 kg arm on top,
                       from the trunk centre  ahead of and beside the centre (6.4.1: the modifications
                                              "significantly change the center of mass, symmetries")
masses per segment     0.12 / 0.08 kg         assumed (3D-printed links; the trunk carries the motors)
damping, armature      0.05 Nms/rad, 2e-3     assumed (bearings, belt drives, the spring's losses)
=====================  =====================  ===============================================================

The torque limit is MuJoCo's actuator ``forcerange``: the spring torque the joint receives is clipped to
+-``motor_torque_limit``; the motor angle itself stays kinematic (the servo is modelled as a position
source that slips past its stall torque rather than stalling).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sbx_fast.envs.robot_task import ControlTiming

__all__ = ["LEG_NAMES", "JOINT_NAMES", "QuadrupedConfig", "make_xml", "norbert"]

LEG_NAMES = ("fl", "fr", "hl", "hr")  # front-left, front-right, hind-left, hind-right
JOINT_NAMES = tuple(f"{leg}_{joint}" for leg in LEG_NAMES for joint in ("hip", "knee"))


@dataclass(frozen=True)
class QuadrupedConfig(ControlTiming):
    """
    Physical parameters of the elastic quadruped (SI units, angles in radians).

    :param spring_stiffness: stiffness ``k`` of each series elastic spring (Nm/rad). The thesis's robot had
        2.75; its modified version about 3.1.
    :param motor_speed_limit: cap on the motors' angular velocity (rad/s); 4 in the real experiments.
    :param trunk_mass: mass of the trunk (kg), electronics and battery included.
    :param thigh_mass: mass of each upper leg segment (kg).
    :param shank_mass: mass of each lower leg segment, foot included (kg).
    :param extra_mass: payload fixed to the trunk (kg); the thesis's modified robot carried about 1.4 more.
    :param payload_pos: centre of the payload relative to the trunk's centre (m, trunk frame: x forward,
        y left, z up); on top of the trunk by default, off-centre on norbert (see ``norbert``)
    :param motor_torque_limit: the most torque a servo drives its spring with (Nm): the actuator's
        ``forcerange``; None removes the limit
    :param hip_joint_range: mechanical range of the front hips (rad; the hind ones mirror it); None: unlimited
    :param knee_joint_range: mechanical range of the front knees (rad; the hind ones mirror it); None: unlimited
    :param segment_length: length of each leg segment, hip to knee and knee to foot (m).
    :param friction: sliding friction coefficient of feet and trunk on the floor.
    :param joint_damping: viscous damping of each joint (Nms/rad).
    :param joint_frictionloss: dry friction of each joint (Nm).
    :param joint_armature: reflected inertia added to each joint (kg m^2).
    :param stance_hip: front hip angle of the standing pose, where the actions' zero maps (rad); the hind
        legs mirror it. Angles are rotations about the lateral (+y) axis.
    :param stance_knee: front knee angle of the standing pose (rad); ``-2 * stance_hip`` puts the foot under
        the hip.
    :param hip_range: half-width of the motor range around the stance hip angle (rad): action +-1 maps there.
    :param knee_range: half-width of the motor range around the stance knee angle (rad).
    :param control_frequency: policy steps per second (Hz); the real robot was trained at 30, simulated at 60.
    :param n_substeps: physics steps per control step; the timestep is exactly ``1 / (f * n_substeps)``.
    :param solver_iterations: constraint solver iterations (the same for MuJoCo and MJX, so both agree).
    :param impratio: frictional-to-normal constraint impedance ratio; above 1 it stops the slow creep of
        MuJoCo's soft contacts, so that a standing robot stands still.
    """

    spring_stiffness: float = 2.75
    motor_speed_limit: float = 4.0
    trunk_mass: float = 2.3
    thigh_mass: float = 0.12
    shank_mass: float = 0.08
    extra_mass: float = 0.0
    payload_pos: tuple[float, float, float] = (0.0, 0.0, 0.04)
    motor_torque_limit: float | None = 1.5
    hip_joint_range: tuple[float, float] | None = (-0.7, 1.7)
    knee_joint_range: tuple[float, float] | None = (-2.2, 0.0)
    segment_length: float = 0.08
    friction: float = 1.0
    joint_damping: float = 0.05
    joint_frictionloss: float = 0.0
    joint_armature: float = 2e-3
    stance_hip: float = 0.5
    stance_knee: float = -1.0
    hip_range: float = 0.8
    knee_range: float = 0.8
    control_frequency: float = 60.0
    n_substeps: int = 8
    solver_iterations: int = 4
    impratio: float = 10.0

    def __post_init__(self) -> None:
        positive = (
            "spring_stiffness",
            "motor_speed_limit",
            "trunk_mass",
            "thigh_mass",
            "shank_mass",
            "segment_length",
            "control_frequency",
            "hip_range",
            "knee_range",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"QuadrupedConfig.{name} must be positive, got {getattr(self, name)}")
        for name in ("extra_mass", "friction", "joint_damping", "joint_frictionloss", "joint_armature"):
            if getattr(self, name) < 0:
                raise ValueError(f"QuadrupedConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.motor_torque_limit is not None and not self.motor_torque_limit > 0:
            raise ValueError(f"QuadrupedConfig.motor_torque_limit must be positive or None, got {self.motor_torque_limit}")
        if len(self.payload_pos) != 3:
            raise ValueError(f"QuadrupedConfig.payload_pos must be (x, y, z) in metres, got {self.payload_pos}")
        for name, stance in (("hip_joint_range", self.stance_hip), ("knee_joint_range", self.stance_knee)):
            bounds = getattr(self, name)
            if bounds is not None and not (len(bounds) == 2 and bounds[0] <= stance <= bounds[1]):
                raise ValueError(f"QuadrupedConfig.{name} must be (low, high) around the stance angle {stance}, got {bounds}")
        self._check_substeps()

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot (kg)."""
        return self.trunk_mass + self.extra_mass + 4 * (self.thigh_mass + self.shank_mass)

    @property
    def joint_ranges(self) -> list[tuple[float, float] | None]:
        """Mechanical range of each joint in ``JOINT_NAMES`` order (None: unlimited); hind legs mirror the front."""
        front = [self.hip_joint_range, self.knee_joint_range]
        hind = [None if r is None else (-r[1], -r[0]) for r in front]
        return front * 2 + hind * 2

    @property
    def stance(self) -> np.ndarray:
        """
        Joint (and motor) angles of the standing pose, in ``JOINT_NAMES`` order.

        The hind legs mirror the front ones (front knees point backward, hind knees forward, as a cat's
        elbows and knees do), so that the stance is symmetric fore and aft.
        """
        front = [self.stance_hip, self.stance_knee]
        return np.array(front * 2 + [-a for a in front] * 2)

    @property
    def motor_half_range(self) -> np.ndarray:
        """Half-widths of the motor ranges around the stance, in ``JOINT_NAMES`` order."""
        return np.tile([self.hip_range, self.knee_range], 4)

    @property
    def stance_height(self) -> float:
        """Height of the trunk's centre when standing on unloaded springs (m)."""
        hip, knee = self.stance_hip, self.stance_knee
        foot_z = self.segment_length * (np.cos(hip) + np.cos(hip + knee))
        return float(foot_z + FOOT_RADIUS)


def norbert(**changes: Any) -> QuadrupedConfig:
    """
    The thesis's modified robot (section 6.4.1): stiffer springs (3.1 Nm/rad), 1.4 kg more (a battery and an
    arm) whose centre of mass sits ahead of and beside the trunk's centre, on top of it (the offset is assumed).

    :param changes: other ``QuadrupedConfig`` fields to override
    """
    values = {"spring_stiffness": 3.1, "extra_mass": 1.4, "payload_pos": (0.03, 0.01, 0.06), **changes}
    return QuadrupedConfig(**values)


# Fixed geometry (m): trunk half-sizes, hip positions, link and foot radii.
TRUNK_HALF = (0.11, 0.06, 0.03)
HIP_X, HIP_Y = 0.09, 0.075
LINK_RADIUS = 0.008
FOOT_RADIUS = 0.012


def make_xml(config: QuadrupedConfig, fixed_base: bool = False) -> str:
    """
    Build the MJCF text of the elastic quadruped.

    :param config: the physical parameters
    :param fixed_base: hang the trunk in the air, fixed to the world (a test bench: the legs swing freely)
    :return: the XML, loadable with ``mujoco.MjModel.from_xml_string``
    """
    c = config
    k = c.spring_stiffness
    length = c.segment_length
    ranges = dict(zip(JOINT_NAMES, c.joint_ranges, strict=True))

    def joint(name: str) -> str:
        bounds = ranges[name]
        return f'<joint name="{name}"/>' if bounds is None else f'<joint name="{name}" range="{bounds[0]} {bounds[1]}"/>'

    legs = []
    for leg in LEG_NAMES:
        x = HIP_X if leg[0] == "f" else -HIP_X
        y = HIP_Y if leg[1] == "l" else -HIP_Y
        legs.append(f"""
      <body name="{leg}_thigh" pos="{x} {y} 0">
        {joint(f"{leg}_hip")}
        <geom name="{leg}_thigh" class="link" fromto="0 0 0 0 0 {-length}" mass="{c.thigh_mass}"/>
        <body name="{leg}_shank" pos="0 0 {-length}">
          {joint(f"{leg}_knee")}
          <geom name="{leg}_shank" class="link" fromto="0 0 0 0 0 {-length}" mass="{0.75 * c.shank_mass}"/>
          <geom name="{leg}_foot" class="collider" type="sphere" size="{FOOT_RADIUS}" pos="0 0 {-length}"
                mass="{0.25 * c.shank_mass}"/>
          <site name="{leg}_foot" pos="0 0 {-length}" size="0.005"/>
        </body>
      </body>""")
    actuators = "\n".join(
        f'    <general name="{name}" joint="{name}" gainprm="{k}" biasprm="0 {-k} 0"/>' for name in JOINT_NAMES
    )
    torque = "" if c.motor_torque_limit is None else f' forcerange="{-c.motor_torque_limit} {c.motor_torque_limit}"'
    px, py, pz = c.payload_pos
    stance = " ".join(f"{angle:.6f}" for angle in c.stance)
    tx, ty, tz = TRUNK_HALF
    return f"""
<mujoco model="elastic_quadruped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{c.timestep:.17g}" integrator="Euler" iterations="{c.solver_iterations}" ls_iterations="8"
          impratio="{c.impratio}"/>
  <default>
    <joint type="hinge" axis="0 1 0" damping="{c.joint_damping}" frictionloss="{c.joint_frictionloss}"
           armature="{c.joint_armature}"/>
    <geom contype="0" conaffinity="0" rgba="0.55 0.6 0.7 1"/>
    <default class="link">
      <geom type="capsule" size="{LINK_RADIUS}" rgba="0.3 0.35 0.4 1"/>
    </default>
    <default class="collider">
      <geom contype="0" conaffinity="1" condim="3" friction="{c.friction} 0.005 0.0001" rgba="0.2 0.2 0.2 1"/>
    </default>
    <general dyntype="integrator" gaintype="fixed" biastype="affine" ctrllimited="true"
             ctrlrange="{-c.motor_speed_limit} {c.motor_speed_limit}"{torque}/>
  </default>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="0" friction="{c.friction} 0.005 0.0001"
          rgba="0.8 0.85 0.8 1"/>
    <body name="trunk" pos="0 0 {0.5 if fixed_base else c.stance_height:.6f}">
      {"" if fixed_base else '<freejoint name="root"/>'}
      <camera name="track" mode="trackcom" pos="0 -0.8 0.25" xyaxes="1 0 0 0 0.3 1"/>
      <geom name="trunk" type="box" size="{tx} {ty} {tz}" mass="{c.trunk_mass}"/>
      <geom name="trunk_collider" class="collider" type="capsule" fromto="{-tx} 0 0 {tx} 0 0" size="{tz}" mass="0"
                rgba="0 0 0 0"/>
      <geom name="payload" type="box" size="0.04 0.04 0.01" pos="{px} {py} {pz}" mass="{c.extra_mass}"
            rgba="0.8 0.5 0.2 {1 if c.extra_mass > 0 else 0}"/>
      <site name="imu" pos="0 0 0" size="0.01"/>{"".join(legs)}
    </body>
  </worldbody>
  <actuator>
{actuators}
  </actuator>
  <sensor>
    <accelerometer name="accelerometer" site="imu"/>
    <gyro name="gyro" site="imu"/>
  </sensor>
  <keyframe>
    <key name="stand" qpos="{"" if fixed_base else f"0 0 {c.stance_height:.6f} 1 0 0 0 "}{stance}" act="{stance}"/>
  </keyframe>
</mujoco>
"""
