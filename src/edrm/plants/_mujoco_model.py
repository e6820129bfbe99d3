"""The electrically driven arm built as a MuJoCo model: an independent implementation of the plant (eq. 1-5).

The arm's bodies come from MuJoCo's own URDF import (a :class:`~edrm.models.UrdfArm`) or are written here from the
two-link arm's data (a :class:`~edrm.models.TwoLinkPlanarArm`); the motors are MuJoCo joint and actuator
attributes (docs/design.md sections 1 and 6):

* the rotor's reflected inertia ``Jm / r^2`` is the joint's ``armature``; the motor's viscous friction ``B / r^2``
  plus the joint's viscous friction is the joint's ``damping``;
* ``L = 0`` (the paper's quasi-static motor, eq. 4): a ``<general>`` actuator on the joint with ``gear = 1 / r``
  (motor angle ``q / r``), ``gainprm[0] = Km / R`` and ``biasprm = (0, 0, -Km Kb / R)``: the joint torque is
  ``(Km / (R r)) u - (Km Kb / (R r^2)) q'``, exactly the joint-side form of eq. (4)-(5), ``Km != Kb`` included;
* ``L > 0``: a ``<dcmotor>`` actuator (``resistance = R``, ``motorconst = Km``, ``inductance = L``, ``gear = 1 / r``)
  whose one activation is the armature current (A): ``L i' = u - R i - Km q' / r`` and force ``Km i``. It needs
  ``Km = Kb`` (MuJoCo's motor has one constant, the geometric mean of the two it is given).

No joint limits, actuator force limits, control limits, joint friction loss, contacts or equality constraints
(edrm's model has none of them); gravity is the arm's; the integrator is MuJoCo's RK4.

Notes
-----
MuJoCo 4.1 forces ``actearly`` on for a ``<dcmotor>`` with inductance (``actearly="false"`` is refused by its
compiler): the force at a state is computed from the current one time step ahead, ``i_next = i + i' (L / R)
(1 - exp(-h R / L))`` (the current equation solved exactly over the step ``h`` with ``q'`` frozen), not from the
current ``i`` itself. MuJoCo's plant with ``L > 0`` is therefore edrm's model changed by ``O(h)``: its error
shrinks only in proportion to the step (docs/design.md, "MuJoCo's inductance state converges at first order"),
and ``qacc`` at a state differs from edrm's ``q''`` by ``(D + Jm / r^2)^-1 (Km / r) (i_next - i)``. ``act_dot``
is edrm's current derivative exactly. With ``L = 0`` there is no activation and no such effect.
"""

from __future__ import annotations

import importlib
import math
import os
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from typing import Any

import numpy as np

from edrm._validation import require_positive
from edrm.errors import ConfigError
from edrm.models import ElectricallyDrivenArm, NoLoad, SinusoidalLoad, StepLoad, TwoLinkPlanarArm, UrdfArm

__all__ = [
    "PAYLOAD_BODY",
    "POINT_MASS_INERTIA",
    "TIP_SITE",
    "MujocoArm",
    "build_mujoco_arm",
    "import_mujoco",
    "mujoco_unsupported_reason",
]

#: Rotational inertia (kg m^2, each principal moment) given to a body that has a mass but (nearly) no rotational
#: inertia: the two-link arm's point masses, and URDF links with a zero (or a thin rod's) inertia. MuJoCo refuses a
#: moving body whose mass or any principal moment is below ``mjMINVAL`` (1e-15), and a ``fullinertia`` with a zero
#: eigenvalue (example-robot-data's finger_edu); edrm's models take such bodies as they are. A body whose smallest
#: principal moment is below this gets this much added to each moment (the identity times it: the same in any axes),
#: which changes the joint-space inertia by a few 1e-12 kg m^2: 3e-12 of it on the paper's arm (D + Jm / r^2 about
#: 1 kg m^2), below every tolerance the tests use.
POINT_MASS_INERTIA = 1e-12

#: The name of the site at the arm's tip frame (``MujocoArm.tip_site`` is its id).
TIP_SITE = "edrm_tip"

#: The name of the body that carries a URDF arm's payload (a child of the tip frame's body).
PAYLOAD_BODY = "edrm_payload"

_INSTALL = "simulation.plant_engine: 'mujoco' needs the mujoco package; install it with pip install \"edrm[mujoco]\""
_EDRM_ENGINE = "use simulation.plant_engine = 'edrm'"
_LOAD_KINDS: dict[type, str] = {StepLoad: "step", SinusoidalLoad: "sinusoid"}


def import_mujoco() -> Any:
    """The ``mujoco`` module, imported on first use.

    Raises
    ------
    ConfigError
        Naming ``simulation.plant_engine`` and how to install MuJoCo, if it cannot be imported.
    """
    try:
        # import_module: the module is Any here, as Pinocchio's is in edrm.models._urdf
        return importlib.import_module("mujoco")
    except ImportError:
        raise ConfigError(_INSTALL) from None


def _numbers(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def mujoco_unsupported_reason(plant: ElectricallyDrivenArm) -> str | None:
    """Why the MuJoCo model would not be this plant exactly: a sentence naming the option, or None.

    Supported: the two-link arm and URDF arms, viscous joint friction (it adds to the joint damping), no load,
    ``L = 0`` with any ``Km`` and ``Kb``, ``L > 0`` with ``Km = Kb`` on every joint.

    Parameters
    ----------
    plant : ElectricallyDrivenArm
        The true plant.

    Returns
    -------
    str or None
        The reason (Coulomb friction, a load torque, ``Km != Kb`` with ``L > 0``, another arm kind), or None.
    """
    arm = plant.arm
    if not isinstance(arm, TwoLinkPlanarArm | UrdfArm):
        return (
            f"arm: a {type(arm).__name__} is not modelled by the MuJoCo plant, which builds the two-link planar arm "
            f"and URDF arms; {_EDRM_ENGINE}"
        )
    friction = plant.friction
    if friction is not None and np.any(friction.coulomb > 0.0):
        return (
            f"friction.coulomb = {_numbers(friction.coulomb)}: the smoothed Coulomb friction law (tanh) is not "
            f"modelled by the MuJoCo plant; set it to 0 or {_EDRM_ENGINE}"
        )
    if not isinstance(plant.load, NoLoad):
        kind = _LOAD_KINDS.get(type(plant.load), type(plant.load).__name__)
        return (
            f"load.kind = {kind!r}: an external load torque is not modelled by the MuJoCo plant; use load.kind = "
            f"'none' or {_EDRM_ENGINE}"
        )
    if plant.has_inductance and np.any(plant.Km != plant.Kb):
        joints = [arm.joint_names[j] for j in np.flatnonzero(plant.Km != plant.Kb)]
        return (
            f"motors.Km / motors.Kb: with L > 0 MuJoCo's dcmotor uses one constant for torque and back EMF, but "
            f"Km = {_numbers(plant.Km)} and Kb = {_numbers(plant.Kb)} differ on joint(s) {', '.join(joints)}; make "
            f"them equal, set motors.L = 0 (where Km != Kb is modelled) or {_EDRM_ENGINE}"
        )
    if plant.has_inductance and plant.current_limit is not None:
        return (
            "motors.current_limit with L > 0: the drive's hold of the current state is not modelled by the MuJoCo "
            f"plant (with L = 0 the limit bounds the voltage, which it is); leave it out, set motors.L = 0 or "
            f"{_EDRM_ENGINE}"
        )
    return None


@dataclass(frozen=True, eq=False)
class MujocoArm:
    """A MuJoCo model of an electrically driven arm and where edrm's state lies in it.

    Every array is in edrm's state order (``plant.arm.joint_names``). A state ``x = [q, q']`` (or ``[q, q', i]``)
    goes in as ``data.qpos[qpos] = q``, ``data.qvel[dof] = q'``, ``data.act[act] = i``, and the voltages as
    ``data.ctrl[actuator] = u`` (V).

    Attributes
    ----------
    model : mujoco.MjModel
        The model: timestep (s) and RK4 integrator set, contacts disabled.
    qpos : numpy.ndarray of int, shape (n,)
        ``qpos`` address of each joint.
    dof : numpy.ndarray of int, shape (n,)
        ``qvel`` / dof address of each joint.
    act : numpy.ndarray of int, shape (n,) or (0,)
        ``act`` address of each joint's armature current (A) when ``L > 0``; empty for ``L = 0`` or disconnected.
    tip_site : int
        Id of the site at the arm's tip frame (the two-link arm: the end of link 2).
    actuator : numpy.ndarray of int, shape (n,) or (0,)
        Id (and ``ctrl`` address) of each joint's motor; empty when the motors are disconnected.
    """

    model: Any
    qpos: np.ndarray
    dof: np.ndarray
    act: np.ndarray
    tip_site: int
    actuator: np.ndarray


def build_mujoco_arm(plant: ElectricallyDrivenArm, *, timestep: float, disconnected: bool = False) -> MujocoArm:
    """The MuJoCo model of ``plant``.

    Parameters
    ----------
    plant : ElectricallyDrivenArm
        The plant (one :func:`mujoco_unsupported_reason` accepts).
    timestep : float
        MuJoCo's RK4 step, s (> 0).
    disconnected : bool
        Leave the motors out (open circuits: no motor torque and no back EMF); the rotors' inertia and the
        damping stay. For energy checks.

    Returns
    -------
    MujocoArm

    Raises
    ------
    ConfigError
        With :func:`mujoco_unsupported_reason`'s sentence for a plant the model would not represent exactly;
        naming ``arm.urdf`` (the arm's ``key``) for a URDF that MuJoCo cannot import; for a bad ``timestep``;
        naming ``simulation.plant_engine`` if MuJoCo is not installed.
    """
    mujoco = import_mujoco()
    step = require_positive("timestep", timestep)
    reason = mujoco_unsupported_reason(plant)
    if reason is not None:
        raise ConfigError(reason)
    arm = plant.arm
    if isinstance(arm, TwoLinkPlanarArm):
        spec = _two_link_spec(mujoco, arm)
        gravity = (0.0, -arm.gravity, 0.0)
        compile_error = "MuJoCo cannot compile the two-link arm"
    else:
        assert isinstance(arm, UrdfArm)  # mujoco_unsupported_reason
        spec = _urdf_spec(mujoco, arm)
        gravity = arm.gravity
        compile_error = f"{arm.key}: MuJoCo cannot import {_urdf_name(arm)}"
    spec.option.timestep = step
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.gravity = list(gravity)
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    _add_motors(mujoco, spec, plant, disconnected)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ConfigError(f"{compile_error}: {_message(exc)}") from None
    joints = arm.joint_names
    actuators = np.array([] if disconnected else [model.actuator(j).id for j in joints], dtype=np.intp)
    # a dcmotor's current is its last activation (MuJoCo's slot order: slew, integral, temperature, bristle, current)
    currents = [model.actuator_actadr[a] + model.actuator_actnum[a] - 1 for a in actuators]
    return MujocoArm(
        model=model,
        qpos=np.array([model.jnt_qposadr[model.joint(j).id] for j in joints], dtype=np.intp),
        dof=np.array([model.jnt_dofadr[model.joint(j).id] for j in joints], dtype=np.intp),
        act=np.array(currents if plant.has_inductance else [], dtype=np.intp),
        tip_site=int(model.site(TIP_SITE).id),
        actuator=actuators,
    )


def _message(exc: Exception) -> str:
    """MuJoCo's error message on one line (its lines joined by "; ")."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())


# -- the motors -----------------------------------------------------------------------------------------------------
def _add_motors(mujoco: Any, spec: Any, plant: ElectricallyDrivenArm, disconnected: bool) -> None:
    """Joint armature and damping from the motors and friction; one actuator per joint unless ``disconnected``."""
    viscous = np.zeros(plant.n_joints) if plant.friction is None else plant.friction.viscous
    for j, name in enumerate(plant.arm.joint_names):
        joint = spec.joint(name)
        if joint is None:  # a URDF joint MuJoCo's import did not keep as a joint
            raise ConfigError(f"arm.joints: MuJoCo's model of the arm has no joint {name!r}")
        joint.armature = float(plant.Jm[j] / plant.r[j] ** 2)  # reflected rotor inertia (design.md section 1)
        joint.damping = [float(plant.B[j] / plant.r[j] ** 2 + viscous[j]), 0.0, 0.0]  # linear only
        joint.frictionloss = 0.0
        joint.stiffness = [0.0, 0.0, 0.0]
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if disconnected:
            continue
        R, Km, Kb, r = (float(v[j]) for v in (plant.R, plant.Km, plant.Kb, plant.r))
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        if plant.has_inductance:
            # the current is the activation; Km = Kb here (mujoco_unsupported_reason), so K = sqrt(Km Kb) = Km
            actuator.set_to_dcmotor(motorconst=[Km, Kb], resistance=R, inductance=[float(plant.L[j]), 0.0])
        else:
            # force on the motor shaft (Km / R) u - (Km Kb / R) theta', theta' = q' / r: eq. (4)-(5) at the joint
            actuator.dyntype = mujoco.mjtDyn.mjDYN_NONE
            actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            actuator.gainprm = [Km / R] + [0.0] * 9
            actuator.biasprm = [0.0, 0.0, -Km * Kb / R] + [0.0] * 7
        actuator.gear = [1.0 / r, 0.0, 0.0, 0.0, 0.0, 0.0]
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE


# -- the two-link arm -----------------------------------------------------------------------------------------------
def _two_link_spec(mujoco: Any, arm: TwoLinkPlanarArm) -> Any:
    """The paper's arm (eq. 38): hinges about +z, point masses at the links' distal ends, the tip site at link 2's."""
    spec = mujoco.MjSpec()
    spec.modelname = "edrm_two_link"
    point = [POINT_MASS_INERTIA] * 3
    link1 = spec.worldbody.add_body(name="link1", mass=arm.m1, ipos=[arm.l1, 0.0, 0.0], inertia=point)
    link1.add_joint(name=arm.joint_names[0], type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0])
    link2 = link1.add_body(
        name="link2", pos=[arm.l1, 0.0, 0.0], mass=arm.m2 + arm.payload_mass, ipos=[arm.l2, 0.0, 0.0], inertia=point
    )  # the payload is a point mass at the tip, as in TwoLinkPlanarArm._tip_mass
    link2.add_joint(name=arm.joint_names[1], type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0])
    link2.add_site(name=TIP_SITE, pos=[arm.l2, 0.0, 0.0])
    return spec


# -- URDF arms ------------------------------------------------------------------------------------------------------
def _urdf_name(arm: UrdfArm) -> str:
    return arm.label or os.path.basename(arm.urdf)


def _urdf_spec(mujoco: Any, arm: UrdfArm) -> Any:
    """MuJoCo's import of ``arm.urdf``, changed into edrm's model of the arm (before the motors are added).

    From the URDF: ``<visual>`` and ``<collision>`` removed (meshes are not shipped), inertials kept as written
    (``balanceinertia``, ``fusestatic`` off). Then: joint limits and effort limits removed, equality constraints
    (MuJoCo's reading of ``<mimic>``) removed, ``link_masses`` applied, the locked joints frozen, the payload added
    and the tip site placed; every moving body with a mass gets at least :data:`POINT_MASS_INERTIA`.
    """
    where = f"{arm.key}: MuJoCo cannot import {_urdf_name(arm)}"
    try:
        root = ElementTree.parse(arm.urdf).getroot()
    except OSError as exc:
        raise ConfigError(f"{where}: the file cannot be read ({exc.strerror or exc})") from None
    except ElementTree.ParseError as exc:
        raise ConfigError(f"{where}: it is not well-formed XML ({exc})") from None
    for parent in root.iter():
        for element in list(parent):
            if element.tag in ("visual", "collision"):
                parent.remove(element)
    for element in list(root):  # the file's own MuJoCo settings would change how it is read: ours replace them
        if element.tag == "mujoco":
            root.remove(element)
    options = ElementTree.SubElement(root, "mujoco")
    ElementTree.SubElement(options, "compiler", balanceinertia="false", fusestatic="false", discardvisual="true")
    # the URDF's joints by name: a tip frame named after a joint is its child link's frame (as in Pinocchio)
    child_links = {
        str(joint.get("name")): str(child.get("link"))
        for joint in root.iter("joint")
        if (child := joint.find("child")) is not None
    }
    try:
        spec = mujoco.MjSpec.from_string(ElementTree.tostring(root, encoding="unicode"))
    except ValueError as exc:
        raise ConfigError(f"{where}: {_message(exc)}") from None

    for equality in list(spec.equalities):  # edrm's URDF model has no mimic coupling (and locked joints do not move)
        spec.delete(equality)
    actuated = set(arm.joint_names)
    locked = dict(arm.locked)
    _override_masses(spec, arm)
    for joint in list(spec.joints):
        if joint.name not in actuated:  # every other movable joint is locked: where arm.locked says, else at 0
            _lock(mujoco, spec, joint, locked.get(joint.name, 0.0))
    tip = spec.body(arm.tip_frame)  # a link; else a joint, whose frame is its child link's
    if tip is None and arm.tip_frame in child_links:
        tip = spec.body(child_links[arm.tip_frame])
    if tip is None:
        raise ConfigError(f"arm.tip_frame: {arm.tip_frame!r} is neither a link nor a joint of {_urdf_name(arm)}")
    if arm.payload_mass > 0.0:
        # the payload in the tip frame: MuJoCo's fullinertia is (ixx, iyy, izz, ixy, ixz, iyz), as payload.inertia
        tip.add_body(
            name=PAYLOAD_BODY,
            mass=arm.payload_mass,
            ipos=list(arm.payload_com),
            fullinertia=list(arm.payload_inertia),
            explicitinertial=True,
        )
    tip.add_site(name=TIP_SITE)
    for body in spec.bodies:
        _ensure_inertia(body)
    return spec


def _welded(body: Any) -> list[Any]:
    """``body`` and the bodies fixed to it (descendants reached through bodies without joints)."""
    group = [body]
    for child in body.bodies:
        if not child.joints:
            group.extend(_welded(child))
    return group


def _override_masses(spec: Any, arm: UrdfArm) -> None:
    """``link_masses``: scale each moving link's merged inertia (the link and the links fixed to it) to the mass.

    As :meth:`edrm.models.UrdfArm._override_masses` does with Pinocchio's merged body: every MuJoCo body of the
    group has its mass and rotational inertia multiplied by ``kg / merged URDF mass`` (the centre of mass stays).
    Done before the locked joints are removed, while the groups are still those of the URDF's movable joints.
    """
    for link, kg in arm.link_masses:
        body = spec.body(link)
        if body is None or not body.joints:
            raise ConfigError(f"arm.link_masses.{link}: {link!r} is not a moving link of {_urdf_name(arm)}")
        group = _welded(body)
        total = sum(float(member.mass) for member in group)
        if not total > 0.0:
            raise ConfigError(f"arm.link_masses.{link}: {link!r} has no mass in {_urdf_name(arm)} to scale")
        factor = kg / total
        for member in group:
            member.mass = float(member.mass) * factor
            if not math.isnan(member.fullinertia[0]):
                member.fullinertia = list(np.asarray(member.fullinertia) * factor)
            else:
                member.inertia = list(np.asarray(member.inertia) * factor)


def _lock(mujoco: Any, spec: Any, joint: Any, value: float) -> None:
    """Delete ``joint`` and move its body to where the joint at ``value`` (rad or m) puts it.

    MuJoCo's joint displaces its body from the pose written in the model by ``value - ref``: a hinge rotates it
    about ``axis`` through ``pos`` (both in the body's frame), a slide translates it along ``axis``.
    """
    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    ref = float(joint.ref)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE and spec.compiler.degree:  # MuJoCo's URDF import sets radians
        ref = math.radians(ref)
    displacement = float(value) - ref
    position = np.asarray(body.pos, dtype=float)
    if body.alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:  # the quaternion is the orientation
        orientation = np.asarray(body.quat, dtype=float)
    else:  # an alternative form (MuJoCo's URDF import writes quaternions; kept general)
        orientation = np.asarray(
            spec.resolve_orientation(spec.compiler.degree, spec.compiler.eulerseq, body.alt), dtype=float
        )
    orientation = orientation / np.linalg.norm(orientation)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, displacement)
        anchor = np.asarray(joint.pos, dtype=float)
        turned = np.zeros(3)
        mujoco.mju_rotVecQuat(turned, anchor, turn)
        shift = np.zeros(3)  # the anchor stays where it is: x -> anchor + turn (x - anchor), in the body's frame
        mujoco.mju_rotVecQuat(shift, anchor - turned, orientation)
        new_orientation = np.zeros(4)
        mujoco.mju_mulQuat(new_orientation, orientation, turn)
        body.pos = list(position + shift)
        body.quat = list(new_orientation)
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        shift = np.zeros(3)
        mujoco.mju_rotVecQuat(shift, axis * displacement, orientation)
        body.pos = list(position + shift)
        body.quat = list(orientation)
    else:  # UrdfArm accepts one-degree-of-freedom joints only
        raise ConfigError(f"arm.locked.{joint.name}: MuJoCo imported joint {joint.name!r} as a {joint.type.name}")
    body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    spec.delete(joint)


def _ensure_inertia(body: Any) -> None:
    """Give a body with a mass but (nearly) no rotational inertia :data:`POINT_MASS_INERTIA` on each moment."""
    if not float(body.mass) > 0.0:
        return
    full = not math.isnan(body.fullinertia[0])
    if full:
        ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in body.fullinertia)
        moments = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    else:
        moments = np.asarray(body.inertia, dtype=float)
    if float(np.min(moments)) >= POINT_MASS_INERTIA:
        return
    # adding c to each principal moment adds c times the identity: the same in any axes
    if full:
        body.fullinertia = [v + (POINT_MASS_INERTIA if k < 3 else 0.0) for k, v in enumerate(body.fullinertia)]
    else:
        body.inertia = [float(v) + POINT_MASS_INERTIA for v in body.inertia]
