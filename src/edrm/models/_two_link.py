"""The paper's planar two-link arm (section 4, eq. 38-39)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from edrm._validation import require_non_negative, require_positive
from edrm.errors import ConfigError, WorkspaceError
from edrm.models._arm import RigidArm

if TYPE_CHECKING:
    from edrm.trajectories import CirclePath, Path


@dataclass(frozen=True, kw_only=True)
class TwoLinkPlanarArm(RigidArm):
    """Planar two-link arm with point masses at the distal ends of the links.

    Joint 1 is measured from the horizontal x axis, joint 2 relative to link 1; gravity acts
    along -y (the arm moves in a vertical plane). Dynamics are the paper's eq. (38); the
    Jacobian is eq. (39) with its typo fixed (``J21 = l1 cos q1 + l2 cos(q1 + q2)``; the paper
    prints ``cos q2``, which is not the derivative of the forward kinematics).

    Parameters
    ----------
    l1, l2 : float
        Link lengths, m.
    m1, m2 : float
        Point masses at the ends of link 1 and link 2, kg.
    gravity : float
        Gravitational acceleration, m/s^2 (0 for a horizontal arm).
    payload_mass : float
        A point mass carried at the tip (the end of link 2), kg: it adds to ``m2`` in every formula
        but stays a parameter of its own, so that the controller's nominal model can leave it out.

    Notes
    -----
    Data of the ``paper`` preset: l1 = 0.4318 m, l2 = 0.6491 m, m1 = 3 kg, m2 = 1 kg,
    g = 9.81 m/s^2 (paper, section 4; the link lengths are those of the PUMA 560's
    links 2 and 3).
    """

    l1: float = 0.4318
    l2: float = 0.6491
    m1: float = 3.0
    m2: float = 1.0
    gravity: float = 9.81
    payload_mass: float = 0.0

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "m1", "m2"):
            object.__setattr__(self, name, require_positive(f"arm.{name}", getattr(self, name)))
        object.__setattr__(self, "gravity", require_non_negative("arm.gravity", self.gravity))
        object.__setattr__(self, "payload_mass", require_non_negative("payload.mass", self.payload_mass))

    @property
    def n_joints(self) -> int:
        return 2

    @property
    def _tip_mass(self) -> float:
        """The mass at the end of link 2: ``m2`` plus the payload, kg."""
        return self.m2 + self.payload_mass

    def parameters(self) -> dict[str, float]:
        """``l1``, ``l2`` (m), ``m1``, ``m2``, ``payload_mass`` (kg) and ``gravity`` (m/s^2)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    def with_parameters(self, values: Mapping[str, float]) -> TwoLinkPlanarArm:
        unknown = [name for name in values if name not in self.parameters()]
        if unknown:
            raise ConfigError(
                f"parameters: {', '.join(map(repr, unknown))} not allowed; the two-link arm's parameters: "
                f"{', '.join(self.parameters())}"
            )
        return replace(self, **{name: float(value) for name, value in values.items()})

    def without_payload(self) -> TwoLinkPlanarArm:
        return replace(self, payload_mass=0.0) if self.payload_mass else self

    # -- dynamics (eq. 38) -------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        l1, l2, m1, m2 = self.l1, self.l2, self.m1, self._tip_mass
        c2 = math.cos(q[1])
        d11 = m1 * l1 * l1 + m2 * (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c2)
        d12 = m2 * (l2 * l2 + l1 * l2 * c2)
        d22 = m2 * l2 * l2
        return np.array([[d11, d12], [d12, d22]])

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        # Christoffel form: C q' = [-2 m2 l1 l2 s2 (q1' q2' + q2'^2 / 2), m2 l1 l2 s2 q1'^2] (eq. 38)
        k = -self._tip_mass * self.l1 * self.l2 * math.sin(q[1])
        return np.array([[k * qd[1], k * (qd[0] + qd[1])], [-k * qd[0], 0.0]])

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        c1 = math.cos(q[0])
        c12 = math.cos(q[0] + q[1])
        g = self.gravity
        return np.array(
            [
                (self.m1 + self._tip_mass) * self.l1 * g * c1 + self._tip_mass * self.l2 * g * c12,
                self._tip_mass * self.l2 * g * c12,
            ]
        )

    def potential_energy(self, q: np.ndarray) -> float:
        y1 = self.l1 * math.sin(q[0])
        y2 = y1 + self.l2 * math.sin(q[0] + q[1])
        return self.gravity * (self.m1 * y1 + self._tip_mass * y2)

    # -- kinematics (eq. 39) -----------------------------------------------------------
    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        q12 = q[0] + q[1]
        return np.array(
            [self.l1 * math.cos(q[0]) + self.l2 * math.cos(q12), self.l1 * math.sin(q[0]) + self.l2 * math.sin(q12)]
        )

    def skeleton(self, q: np.ndarray) -> np.ndarray:
        """The arm as points to draw: the base, the elbow and the tip, in the plane z = 0.

        Parameters
        ----------
        q : array_like, shape (2,)
            Joint angles, rad.

        Returns
        -------
        numpy.ndarray, shape (3, 3)
            Rows ``(x, y, z)`` in m: the base (the origin), the elbow (the end of link 1) and the tip, whose
            ``(x, y)`` is :meth:`forward_kinematics`.
        """
        q1, q12 = float(q[0]), float(q[0]) + float(q[1])
        elbow = (self.l1 * math.cos(q1), self.l1 * math.sin(q1))
        tip = (elbow[0] + self.l2 * math.cos(q12), elbow[1] + self.l2 * math.sin(q12))
        return np.array([[0.0, 0.0, 0.0], [elbow[0], elbow[1], 0.0], [tip[0], tip[1], 0.0]])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        l1, l2 = self.l1, self.l2
        return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])

    def jacobian_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        l1, l2 = self.l1, self.l2
        w12 = qd[0] + qd[1]
        return np.array(
            [
                [-l1 * c1 * qd[0] - l2 * c12 * w12, -l2 * c12 * w12],
                [-l1 * s1 * qd[0] - l2 * s12 * w12, -l2 * s12 * w12],
            ]
        )

    def inverse_kinematics(
        self,
        h: np.ndarray,
        *,
        q_guess: np.ndarray | None = None,
        elbow: Literal["q2-positive", "q2-negative"] = "q2-positive",
    ) -> np.ndarray:
        """Joint angles that put the end effector at ``h`` (closed form).

        Parameters
        ----------
        h : array_like, shape (2,)
            Task-space point (x, y), m.
        q_guess : array_like, shape (2,), optional
            When given, the branch whose ``q2`` has the sign of ``q_guess[1]`` (``elbow`` is then not used).
        elbow : {"q2-positive", "q2-negative"}
            Which of the two branches to return (the sign of ``q2``).

        Returns
        -------
        numpy.ndarray, shape (2,)
            ``q`` in rad, with ``q2`` in [0, pi] or [-pi, 0].

        Raises
        ------
        WorkspaceError
            If ``h`` is farther than ``l1 + l2`` or nearer than ``|l1 - l2|`` from the base.
        """
        if q_guess is not None:
            elbow = "q2-negative" if float(np.asarray(q_guess, dtype=float)[1]) < 0.0 else "q2-positive"
        if elbow not in ("q2-positive", "q2-negative"):
            raise ConfigError(f"elbow: {elbow!r} is not allowed; use 'q2-positive' or 'q2-negative'")
        x, y = float(h[0]), float(h[1])
        radius_sq = x * x + y * y
        cos_q2 = (radius_sq - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        if not (-1.0 <= cos_q2 <= 1.0) or not math.isfinite(cos_q2):
            raise WorkspaceError(
                f"h = ({x:.6g}, {y:.6g}) m is outside the workspace: its distance from the base, "
                f"{math.sqrt(radius_sq):.6g} m, must lie in [{abs(self.l1 - self.l2):.6g}, {self.l1 + self.l2:.6g}] m"
            )
        q2 = math.acos(cos_q2)
        if elbow == "q2-negative":
            q2 = -q2
        q1 = math.atan2(y, x) - math.atan2(self.l2 * math.sin(q2), self.l1 + self.l2 * math.cos(q2))
        return np.array([q1, q2])

    # -- workspace ------------------------------------------------------------------------
    @property
    def reach(self) -> tuple[float, float]:
        """``(|l1 - l2|, l1 + l2)``: the nearest and farthest distance from the base the end effector reaches, m.

        The workspace is the annulus between them, centred on the base (the origin).
        """
        return abs(self.l1 - self.l2), self.l1 + self.l2

    def describe_workspace(self, point: np.ndarray | None = None) -> str:
        """The workspace in words, for messages (the inner and outer radii, whichever ``point`` violates)."""
        near, far = self.reach
        return f"the arm reaches {near:.6g} m <= |h| <= {far:.6g} m from its base (|l1 - l2| to l1 + l2 of [arm])"

    def reachable(self, points: np.ndarray) -> np.ndarray:
        """Which task-space points lie in the workspace (where :meth:`inverse_kinematics` has a solution).

        Parameters
        ----------
        points : array_like, shape (K, 2)
            Points (x, y), m.

        Returns
        -------
        numpy.ndarray of bool, shape (K,)
        """
        # the same test as inverse_kinematics, so that a point found reachable has joint angles
        radius_sq = np.sum(np.square(np.asarray(points, dtype=float).reshape(-1, 2)), axis=1)
        cos_q2 = (radius_sq - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        return (cos_q2 >= -1.0) & (cos_q2 <= 1.0)

    def workspace_violation(
        self, path: Path, *, duration: float, period: float, q_guess: np.ndarray | None = None
    ) -> tuple[float, np.ndarray] | None:
        """The first time in ``[0, duration]`` at which ``path`` is outside the workspace, and its point there.

        Parameters
        ----------
        path : edrm.trajectories.Path
            The desired path ``Vd(t)``.
        duration : float
            The horizon, s.
        period : float
            The control period, s: a path that is neither a circle nor a point is checked at the
            control instants ``k period`` (where the reference model reads it).
        q_guess : array_like, optional
            Not used: the workspace is the annulus whatever the branch.

        Returns
        -------
        (float, numpy.ndarray of shape (2,)) or None
            ``(t, Vd(t))`` where the path first leaves the workspace (for a circle, exactly where it
            crosses the annulus's boundary; t = 0 when it starts outside), or None if it stays inside.
        """
        from edrm.trajectories import CirclePath, PointPath

        if path.n_task != 2:
            raise ConfigError(f"path: {path.n_task} coordinates; the two-link arm's task has 2 (x, y)")
        start = path.position(0.0)
        if not self.reachable(start[None, :])[0]:
            return 0.0, start
        if isinstance(path, PointPath):
            return None
        if isinstance(path, CirclePath):
            return self._circle_violation(path, duration)
        chunk = 65_536
        samples = int(round(duration / period)) + 1
        for first in range(0, samples, chunk):
            times = np.arange(first, min(first + chunk, samples)) * period
            outside = np.flatnonzero(~self.reachable(path.positions(times)))
            if outside.size:
                return float(times[outside[0]]), path.position(float(times[outside[0]]))
        return None

    def _circle_violation(self, path: CirclePath, duration: float) -> tuple[float, np.ndarray] | None:
        """:meth:`workspace_violation` of a circle that starts inside: where it first crosses the annulus's edge.

        With ``beta = w t + phase - angle(center)``, the squared distance from the base is
        ``|c|^2 + R^2 + 2 |c| R cos(beta)``: the path crosses the circles of radius ``|l1 - l2|``
        and ``l1 + l2`` where ``cos(beta)`` takes two values, i.e. at most four times per turn.
        Between two crossings it is inside or outside throughout; the path is periodic, so the
        first turn decides.
        """
        rate = path.angular_rate
        center_distance = float(np.hypot(*path.center))
        if rate == 0.0 or center_distance == 0.0:  # a point, or a circle about the base: as at t = 0
            return None
        radius = path.radius
        beta0 = path.phase - math.atan2(path.center[1], path.center[0])
        turn = 2.0 * math.pi / abs(rate)
        crossings = []
        for edge in self.reach:
            cosine = (edge**2 - center_distance**2 - radius**2) / (2.0 * center_distance * radius)
            if abs(cosine) < 1.0:  # |cos| >= 1: the circle stays on one side of (or touches) this edge
                for beta in (math.acos(cosine), -math.acos(cosine)):
                    crossings.append(((beta - beta0) * math.copysign(1.0, rate)) % (2.0 * math.pi) / abs(rate))
        crossings.sort()
        for index, t in enumerate(crossings):
            if t >= duration:
                break
            after = crossings[index + 1] if index + 1 < len(crossings) else crossings[0] + turn
            if not self.reachable(path.position(0.5 * (t + after))[None, :])[0]:
                return t, path.position(t)
        return None

    def inverse_kinematics_branches(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both inverse-kinematics solutions ``(q2-positive, q2-negative)``; see :meth:`inverse_kinematics`."""
        return self.inverse_kinematics(h, elbow="q2-positive"), self.inverse_kinematics(h, elbow="q2-negative")
