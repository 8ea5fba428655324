"""The paper's Lagrangian model (eqs. 2–16), its linearization (eqs. 17–22), ZOH (23–29).

Generalized coordinates (eq. 13) ``q = [θr, φ, θw, ψ]``: reaction wheel angle relative to
the body, roll, travel wheel angle relative to the ground, pitch. State (eq. 17)
``x = [θ̇r, φ, φ̇, θ̇w, ψ, ψ̇]``; inputs ``u = [duty_rw, duty_wheel]`` in [-1, 1].

Two force models (docs/model.md, "Where the paper is inconsistent"):

``"consistent"`` (default, what a physics engine does)
    θr is relative, so the reaction wheel motor does virtual work τr δθr only: its
    generalized force on φ is 0. Each joint's viscous friction acts on the joint's own
    relative speed (θ̇r; θ̇w − ψ̇).
``"paper"`` (eqs. 13–14 read literally, friction read as velocities)
    τ = [τr, −τr, τw, −τw] and B_ν = [Bvr θ̇r, −Bvr θ̇r, Bvw θ̇w, −Bvw θ̇w].

Both use K_tw in eq. 16 (the paper prints K_er; its published B_w matches K_tw). The
convex rim's radius of curvature r (``robot.rim_radius``) is carried into the positions
(eqs. 2–4 generalize with the roll pivot at height r: the paper is r = 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from twin.motor import motor_torque
from twin.params import Params
from twin.runlog import INPUT_NAMES, STATE_NAMES

ForceModel = Literal["consistent", "paper"]

# Published continuous-time model, eqs. 20–22 (x = [θ̇r, φ, φ̇ | θ̇w, ψ, ψ̇]).
PAPER_A_ROLL = np.array(
    [[-52.1139, -21.9599, 0.0], [0.0, 0.0, 1.0], [5.1226, 21.9599, 0.0]]
)
PAPER_A_PITCH = np.array(
    [[-67.5793, -151.8787, 44.9081], [0.0, 0.0, 1.0], [15.6751, 58.3574, -10.4165]]
)
PAPER_B_ROLL = np.array([557.0062, 0.0, -54.7512])
PAPER_B_PITCH = np.array([400.2352, 0.0, -92.8352])

# Published discrete-time model (eqs. 26–29) and gain (eq. 38), for comparison in tests.
PAPER_PHI_ROLL = np.array(
    [[0.5938, -0.1712, -0.0009], [0.0002, 1.0011, 0.0100], [0.0399, 0.2149, 1.0011]]
)
PAPER_PHI_PITCH = np.array(
    [[0.5305, -1.0150, 0.3062], [0.0006, 1.0025, 0.0096], [0.1090, 0.4669, 0.9301]]
)
PAPER_GAMMA_ROLL = np.array([4.3413, -0.0023, -0.4269])
PAPER_GAMMA_PITCH = np.array([2.7807, -0.0036, -0.6453])
PAPER_K_ROLL = np.array([-0.2819, -14.5076, -3.1595])
PAPER_K_PITCH = np.array([-0.3410, -9.3838, -1.6206])

@dataclass(frozen=True)
class Axis:
    """One tilt axis of the state (eq. 17) by name: its three states and its input.

    The paper's per-axis order (eqs. 20–22) is ``states`` = (wheel speed, angle, rate).
    """

    name: str
    wheel_speed: str
    angle: str
    rate: str
    input: str

    @property
    def states(self) -> tuple[str, str, str]:
        """(wheel speed, angle, rate): the paper's per-axis state order."""
        return (self.wheel_speed, self.angle, self.rate)

    @property
    def indices(self) -> list[int]:
        """Positions of :attr:`states` in the 6-state (``twin.runlog.STATE_NAMES``)."""
        return [STATE_NAMES.index(n) for n in self.states]

    @property
    def input_index(self) -> int:
        """Position of :attr:`input` in the inputs (``twin.runlog.INPUT_NAMES``)."""
        return INPUT_NAMES.index(self.input)


ROLL = Axis("roll", "rw_speed", "roll", "roll_rate", "duty_rw")
"""Roll: the reaction wheel's speed θ̇r, φ, φ̇; driven by the reaction wheel's duty."""
PITCH = Axis("pitch", "wheel_speed", "pitch", "pitch_rate", "duty_wheel")
"""Pitch: the travel wheel's speed θ̇w, ψ, ψ̇; driven by the travel wheel's duty."""
AXES: dict[str, Axis] = {"roll": ROLL, "pitch": PITCH}
"""The two axes by name: the one definition of which state belongs to which axis."""


def block_diag_model(a_roll: np.ndarray, a_pitch: np.ndarray, b_roll: np.ndarray,
                     b_pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Assemble eqs. 18–19: A = diag(A_r, A_w), B = diag(B_r, B_w), placed by state name."""
    a = np.zeros((len(STATE_NAMES), len(STATE_NAMES)))
    b = np.zeros((len(STATE_NAMES), len(INPUT_NAMES)))
    for axis, a3, b3 in ((ROLL, a_roll, b_roll), (PITCH, a_pitch, b_pitch)):
        a[np.ix_(axis.indices, axis.indices)] = a3
        b[axis.indices, axis.input_index] = np.ravel(b3)
    return a, b


@dataclass(frozen=True)
class LinearModel:
    """A continuous-time linear model ``ẋ = A x + B u`` in the paper's state order."""

    name: str
    A: np.ndarray
    B: np.ndarray
    states: tuple[str, ...] = STATE_NAMES
    inputs: tuple[str, ...] = INPUT_NAMES
    notes: str = ""

    @property
    def eig(self) -> np.ndarray:
        """Open-loop eigenvalues [1/s], sorted by real part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((ev.imag, ev.real))]

    def b(self, state: str, input_name: str) -> float:
        """B's entry by name: the effect of input ``input_name`` on ``state``'s derivative."""
        return float(self.B[self.states.index(state), self.inputs.index(input_name)])

    def axis(self, axis: str) -> tuple[np.ndarray, np.ndarray]:
        """One axis's block on its states (wheel speed, angle, rate): A (3, 3), B (3, 1)."""
        ax = AXES[axis]
        rows = [self.states.index(n) for n in ax.states]
        return self.A[np.ix_(rows, rows)], self.B[rows][:, [self.inputs.index(ax.input)]]


def paper_model() -> LinearModel:
    """The published A, B of eqs. 20–22."""
    a, b = block_diag_model(PAPER_A_ROLL, PAPER_A_PITCH, PAPER_B_ROLL, PAPER_B_PITCH)
    return LinearModel("paper", a, b, notes="Neves & Angélico, eqs. 20-22")


class UnicycleDynamics:
    """The nonlinear Lagrangian model, eqs. 2–16, with a convex rim of radius r.

    Positions of the three centres of mass (wheel, body, reaction wheel) generalize
    eqs. 2–4 with the pitch lever ℓ_i ∈ {0, L, L+d} and c_i = R_w − r + ℓ_i cos ψ::

        p_i = [R_w θw + ℓ_i sin ψ,  r φ + c_i sin φ,  r + c_i cos φ]

    (r = 0 is the paper). The mass matrix follows from eq. 5–10 as
    ``M(q) = Σ m_i J_iᵀ J_i + rotational terms`` and the equations of motion from eq. 13,
    ``M q̈ + Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q + ∂U/∂q = Q(q̇, u)``.
    """

    def __init__(self, params: Params, forces: ForceModel = "consistent") -> None:
        if forces not in ("consistent", "paper"):
            raise ValueError(f"unknown force model {forces!r}")
        self.params = params
        self.forces = forces
        rb = params.robot
        self.masses = np.array([rb.wheel_mass, rb.body_mass, rb.rw_mass])
        self.levers = np.array([0.0, rb.body_com_height, rb.rw_height])

    def jacobians(self, q: np.ndarray) -> np.ndarray:
        """∂p_i/∂q for the three CMs, shape (3 bodies, 3 coords, 4 q)."""
        rb = self.params.robot
        _, phi, _, psi = q
        r = rb.rim_radius
        c = rb.wheel_radius - r + self.levers * np.cos(psi)
        jac = np.zeros((3, 3, 4))
        jac[:, 1, 1] = r + c * np.cos(phi)
        jac[:, 2, 1] = -c * np.sin(phi)
        jac[:, 0, 2] = rb.wheel_radius
        jac[:, 0, 3] = self.levers * np.cos(psi)
        jac[:, 1, 3] = -self.levers * np.sin(psi) * np.sin(phi)
        jac[:, 2, 3] = -self.levers * np.sin(psi) * np.cos(phi)
        return jac

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), 4×4 [kg m²], eqs. 5–10."""
        rb = self.params.robot
        jac = self.jacobians(q)
        m = np.einsum("i,iak,ial->kl", self.masses, jac, jac)
        # Rotational energy, eq. 10: Jw θ̇w², Jbr ψ̇², Jr (θ̇r + φ̇)², Jbw φ̇².
        m[2, 2] += rb.wheel_inertia
        m[3, 3] += rb.body_rw_pitch_inertia
        m[0:2, 0:2] += rb.rw_inertia
        m[1, 1] += rb.body_wheel_roll_inertia
        return m

    def potential_gradient(self, q: np.ndarray) -> np.ndarray:
        """∂U/∂q [N m] of eq. 11 (with the rim: heights r + c_i cos φ)."""
        rb = self.params.robot
        _, phi, _, psi = q
        c = rb.wheel_radius - rb.rim_radius + self.levers * np.cos(psi)
        g = rb.gravity
        grad = np.zeros(4)
        grad[1] = -g * np.sum(self.masses * c) * np.sin(phi)
        grad[3] = -g * np.sum(self.masses * self.levers) * np.sin(psi) * np.cos(phi)
        return grad

    def generalized_forces(self, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Q(q̇, u) of eqs. 13–16: motor torques, their reactions and viscous friction."""
        p = self.params
        th_r_d, _, th_w_d, psi_d = qd
        rel_w = th_w_d - psi_d
        # Net joint torques: motor law with viscous friction on the joint speed.
        net_r = motor_torque(p.motor_rw, u[0], th_r_d)
        net_w = motor_torque(p.motor_wheel, u[1], rel_w)
        out = np.zeros(4)
        out[0] = net_r
        if self.forces == "consistent":
            out[2] = net_w
        else:
            # eq. 14 adds -τr on φ; eq. 13 puts the wheel's friction on θ̇w, not θ̇w − ψ̇.
            out[1] = -net_r
            bw = p.motor_wheel.viscous_friction
            out[2] = net_w + bw * rel_w - bw * th_w_d
        out[3] = -out[2]
        return out

    def accelerations(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """q̈ from the Lagrange equation (eq. 13); Coriolis terms by central differences of M."""
        m = self.mass_matrix(q)
        eps = 1e-7
        dm = np.zeros((4, 4, 4))  # dm[k] = ∂M/∂q_k; only φ and ψ enter M
        for k in (1, 3):
            dq = np.zeros(4)
            dq[k] = eps
            dm[k] = (self.mass_matrix(q + dq) - self.mass_matrix(q - dq)) / (2 * eps)
        m_dot = np.einsum("kij,k->ij", dm, qd)
        dke = 0.5 * np.einsum("i,kij,j->k", qd, dm, qd)
        rhs = self.generalized_forces(qd, u) - m_dot @ qd + dke - self.potential_gradient(q)
        return np.linalg.solve(m, rhs)

    def state_derivative(self, x: np.ndarray, u: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """ẋ for the paper's state, given the (ignorable) wheel angles [θr, θw]."""
        q = np.array([angles[0], x[1], angles[1], x[4]])
        qd = np.array([x[0], x[2], x[3], x[5]])
        qdd = self.accelerations(q, qd, u)
        return np.array([qdd[0], x[2], qdd[1], qdd[2], x[5], qdd[3]])

    def linearize(self, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """A, B at upright (x = 0, u = 0) by central differences of :meth:`state_derivative`."""
        zero = np.zeros(2)
        a = np.zeros((6, 6))
        b = np.zeros((6, 2))
        for i in range(6):
            dx = np.zeros(6)
            dx[i] = eps
            a[:, i] = (self.state_derivative(dx, zero, zero)
                       - self.state_derivative(-dx, zero, zero)) / (2 * eps)
        for j in range(2):
            du = np.zeros(2)
            du[j] = eps
            b[:, j] = (self.state_derivative(np.zeros(6), du, zero)
                       - self.state_derivative(np.zeros(6), -du, zero)) / (2 * eps)
        return a, b


def derived_model(params: Params | None = None, forces: ForceModel = "consistent") -> LinearModel:
    """A, B derived from the parameters by linearizing :class:`UnicycleDynamics` at upright."""
    params = params or Params()
    a, b = UnicycleDynamics(params, forces).linearize()
    # Entries that are structurally zero come out ~1e-10 from the differences: clean them.
    a[np.abs(a) < 1e-8] = 0.0
    b[np.abs(b) < 1e-8] = 0.0
    name = "derived" if forces == "consistent" else "derived-paper-forces"
    return LinearModel(name, a, b, notes=f"linearized Lagrangian model, {forces} forces")


def closed_form_model(params: Params | None = None) -> LinearModel:
    """The consistent model's A, B in closed form (a second, independent derivation).

    Roll: with I_φ = Σ m_i h_i² + J_bw (h_i = R_w + ℓ_i, about the contact point) and
    G_φ = g Σ m_i (h_i − r), the roll equations are ``I_φ φ̈ = G_φ φ − τr`` and
    ``J_r (θ̈r + φ̈) = τr``. Pitch: the 2×2 mass matrix of (θw, ψ) at upright, gravity
    g Σ m_i ℓ_i, and the wheel motor torque ±τw on (θw, ψ).
    """
    params = params or Params()
    rb = params.robot
    masses = np.array([rb.wheel_mass, rb.body_mass, rb.rw_mass])
    levers = np.array([0.0, rb.body_com_height, rb.rw_height])
    h = rb.wheel_radius + levers
    i_phi = float(np.sum(masses * h**2) + rb.body_wheel_roll_inertia)
    g_phi = rb.gravity * float(np.sum(masses * (h - rb.rim_radius)))
    kr, dr = params.motor_rw.duty_gain, params.motor_rw.damping
    # φ̈ = (G φ − τ)/I, θ̈r = τ/Jr − φ̈, τ = kr u − dr θ̇r
    a_r = np.array([
        [-dr / rb.rw_inertia - dr / i_phi, -g_phi / i_phi, 0.0],
        [0.0, 0.0, 1.0],
        [dr / i_phi, g_phi / i_phi, 0.0],
    ])
    b_r = np.array([kr / rb.rw_inertia + kr / i_phi, 0.0, -kr / i_phi])
    m11 = rb.total_mass * rb.wheel_radius**2 + rb.wheel_inertia
    m12 = rb.wheel_radius * float(np.sum(masses * levers))
    m22 = float(np.sum(masses * levers**2)) + rb.body_rw_pitch_inertia
    g_psi = rb.gravity * float(np.sum(masses * levers))
    minv = np.linalg.inv(np.array([[m11, m12], [m12, m22]]))
    kw, dw = params.motor_wheel.duty_gain, params.motor_wheel.damping
    # Generalized force vector of a joint torque τ on (θw, ψ) is τ [1, −1].
    e = minv @ np.array([1.0, -1.0])
    gcol = minv @ np.array([0.0, g_psi])
    # τ = kw u − dw (θ̇w − ψ̇); rows θ̈w and ψ̈.
    a_w = np.array([
        [-dw * e[0], gcol[0], dw * e[0]],
        [0.0, 0.0, 1.0],
        [-dw * e[1], gcol[1], dw * e[1]],
    ])
    b_w = np.array([kw * e[0], 0.0, kw * e[1]])
    a, b = block_diag_model(a_r, a_w, b_r, b_w)
    return LinearModel("closed-form", a, b)
