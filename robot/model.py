"""CasADi model of an arm: kinematics (eqs. 2–4) and dynamics (eq. 5), for any n, planar
or spatial.

Coordinates (robot/parameters.py): q = s·θ[free_joints], the locked joints at θ = 0. A planar
arm moves in the plane of two base axes, x measured from the shoulder (the paper's PUMA:
q = −[θ2, θ3, θ5], x1 = base x, x2 = base z − d1); a spatial arm's x is in base coordinates.

Every function takes `p`, the runtime parameters [L, g, payload_mass, rotor_inertia]
(`RUNTIME_PARAMETERS`), so one compiled model serves any of those values. The dynamics come
from the Lagrangian of all DH links with the locked joints fixed, which equals the rows and
columns of the free joints of the full model.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from selfmotion.robot.parameters import RUNTIME_PARAMETERS, ArmParameters, dh_transform


class ArmModel:
    """The arm's equations as CasADi functions, built once from `ArmParameters` (when one
    is first used).

    Functions (q, qd, qdd, tau: n-vectors; p: runtime parameters; k = 2 planar, 3 spatial;
    s = the link segments):

    - ``fk(q, p) → x``: the task's coordinates: the tool point, eq. (2), m (k), and where the
      orientation is held (`ArmParameters.orientation`) its error from R_d, the rotation
      E = R_dᵀR's scaled Gibbs vector φ = 2 vee(E − Eᵀ)/(1 + tr E) = 2 tan(θ/2)·axis, rad:
      ≈ θ·axis near R_d, zero only there (½ vee(E − Eᵀ) = sin θ·axis is zero at θ = π too),
      singular only at θ = π (m = k + 3 in all; `ArmParameters.target` gives its desired
      value).
    - ``jacobian(q, p) → J``: m×n, eq. (4).
    - ``jdot_qdot(q, qd, p) → J̇·q̇``: m-vector, m/s² (and 1/s² for φ).
    - ``joint_points(q, p) → P``: k×(s+1), the link segments' end points, the tool point
      last, m (the capsules' axes).
    - ``frame_points(q, p) → P``: k×(n+1), the origin of each free joint's axis frame, then
      the tool point, m (the FMU's point outputs; the planar presets' joint_points).
    - ``rotation(q, p) → R``: 3×3, the last DH frame's orientation in the base frame.
    - ``angular_jacobian(q, p) → Jω``: 3×n, ω = Jω·q̇, rad/s.
    - ``inertia(q, p) → A``: n×n, kg·m².
    - ``bias(q, qd, p) → Q``: Coriolis, centrifugal and gravity torques, N·m.
    - ``gravity_torque(q, p) → G``: N·m.
    - ``inverse_dynamics(q, qd, qdd, p) → tau``: eq. (5).
    - ``forward_dynamics(q, qd, tau, p) → qdd = A⁻¹(τ − Q)``.
    - ``energy(q, qd, p) → [kinetic, potential]``: J.
    """

    def __init__(self, params: ArmParameters) -> None:
        self.params = params
        self.n = params.n
        self.link_names = params.link_names
        self.p0 = self.params.runtime_vector()
        self.q = ca.SX.sym("q", self.n)
        self.qd = ca.SX.sym("qd", self.n)
        self.qdd = ca.SX.sym("qdd", self.n)
        self.tau = ca.SX.sym("tau", self.n)
        self.p = ca.SX.sym("p", len(RUNTIME_PARAMETERS))

    FUNCTIONS = frozenset(("fk", "jacobian", "jdot_qdot", "joint_points", "frame_points",
                           "rotation", "angular_jacobian", "inertia", "bias", "gravity_torque",
                           "inverse_dynamics", "forward_dynamics", "energy"))
    """Built together, on first use: a run whose law, recorder and start come from the
    cache builds none (the 7R arm's take 0.3 s)."""

    def __getattr__(self, name: str) -> ca.Function:
        if name not in ArmModel.FUNCTIONS:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        self._build()
        return self.__dict__[name]

    def _build(self) -> None:
        P = self.params
        q, qd, qdd, tau, p = self.q, self.qd, self.qdd, self.tau, self.p
        runtime = {r.field: p[i] for i, r in enumerate(RUNTIME_PARAMETERS)}
        tool_length, g = runtime["tool_length"], runtime["gravity"]
        payload_mass, rotor_on = runtime["payload_mass"], runtime["rotor_inertia"]

        dh = len(P.d)
        theta = [ca.SX(0.0)] * dh
        for i, j in enumerate(P.free_joints):
            theta[j] = P.joint_sign * q[i]
        frames = [ca.SX.eye(4)]
        for j in range(dh):
            frames.append(frames[-1] @ dh_transform(P.convention, theta[j], P.d[j], P.a[j],
                                                    P.alpha[j]))
        up = P.up

        def coordinates(p_world: ca.SX) -> ca.SX:
            return ca.vertcat(*(p_world[k] - P.shoulder[k] for k in P.axes))

        tool_world = frames[dh][:3, 3] + tool_length * frames[dh][:3, P.tool_axis]
        points = [coordinates(frames[k][:3, 3]) for k in P.point_frames]
        points.append(coordinates(tool_world))
        axis_points = [coordinates(frames[P.axis_frame(j)][:3, 3]) for j in P.free_joints]
        axis_points.append(coordinates(tool_world))
        x = points[-1]
        if P.orientation:  # φ = 2 vee(E − Eᵀ)/(1 + tr E), E = R_dᵀR: 2 tan(θ/2)·axis
            E = ca.DM(np.array(P.orientation).reshape(3, 3)).T @ frames[dh][:3, :3]
            x = ca.vertcat(x, 2 * ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0],
                                             E[1, 0] - E[0, 1]) / (1 + ca.trace(E)))
        J = ca.jacobian(x, q)
        jdot_qdot = ca.jtimes(J @ qd, q, qd)

        # Lagrangian of all DH links (locked joints fixed) plus the payload point mass:
        # A = Σ m Jvᵀ Jv + (RᵀJω)ᵀ I (RᵀJω) + m_p J_pᵀ J_p + diag(G²·Jm).
        A = ca.SX.zeros(self.n, self.n)
        potential = ca.SX(0.0)
        # Free joint j turns about the z axis of its axis frame; q = s·θ, so ∂ω/∂q̇ = s·z_j.
        free_axes = [(j, P.joint_sign * frames[P.axis_frame(j)][:3, 2]) for j in P.free_joints]
        for j, link in enumerate(P.links):
            R = frames[j + 1][:3, :3]
            com = frames[j + 1][:3, 3] + R @ ca.DM(link.com)
            Jv = ca.jacobian(com, q)
            Jw = ca.horzcat(*[axis if jj <= j else ca.SX.zeros(3) for jj, axis in free_axes])
            Jw_body = R.T @ Jw
            if len(link.inertia) == 3:  # principal moments: the planar presets' expression
                rotational = Jw_body.T @ (ca.DM(link.inertia) * Jw_body)
            else:
                rotational = Jw_body.T @ ca.DM(link.tensor) @ Jw_body
            A += link.mass * (Jv.T @ Jv) + rotational
            potential += link.mass * g * com[up]
        J_tool = ca.jacobian(tool_world, q)
        Jw_tool = ca.horzcat(*[axis for _, axis in free_axes])
        A += payload_mass * (J_tool.T @ J_tool)
        A += rotor_on * ca.diag(ca.DM(P.reflected_rotor_inertia))
        A = ca.cse(A)
        kinetic = 0.5 * ca.dot(qd, A @ qd)
        potential += payload_mass * g * tool_world[up]

        gravity_torque = ca.gradient(potential, q)
        # Q = Ȧ q̇ − ∂T/∂q + G = C(q, q̇) q̇ + G.
        Q = ca.cse(ca.jtimes(A @ qd, q, qd) - ca.gradient(kinetic, q) + gravity_torque)
        qdd_fd = ca.cse(ca.solve(A, tau - Q))

        F = ca.Function
        self.fk = F("fk", [q, p], [x], ["q", "p"], ["x"])
        self.jacobian = F("jacobian", [q, p], [J], ["q", "p"], ["J"])
        self.jdot_qdot = F("jdot_qdot", [q, qd, p], [jdot_qdot], ["q", "qd", "p"], ["jdot_qdot"])
        self.joint_points = F("joint_points", [q, p], [ca.horzcat(*points)], ["q", "p"], ["P"])
        self.frame_points = F("frame_points", [q, p], [ca.horzcat(*axis_points)], ["q", "p"],
                              ["P"])
        self.rotation = F("rotation", [q, p], [frames[dh][:3, :3]], ["q", "p"], ["R"])
        self.angular_jacobian = F("angular_jacobian", [q, p], [Jw_tool], ["q", "p"], ["Jw"])
        self.inertia = F("inertia", [q, p], [A], ["q", "p"], ["A"])
        self.bias = F("bias", [q, qd, p], [Q], ["q", "qd", "p"], ["Q"])
        self.gravity_torque = F("gravity_torque", [q, p], [gravity_torque], ["q", "p"], ["G"])
        self.inverse_dynamics = F(
            "inverse_dynamics", [q, qd, qdd, p], [A @ qdd + Q], ["q", "qd", "qdd", "p"], ["tau"]
        )
        self.forward_dynamics = F(
            "forward_dynamics", [q, qd, tau, p], [qdd_fd], ["q", "qd", "tau", "p"], ["qdd"]
        )
        self.energy = F(
            "energy", [q, qd, p], [ca.vertcat(kinetic, potential)], ["q", "qd", "p"], ["E"]
        )
