"""What ``twin model`` reports: the paper's, the derived and the identified linear models.

:func:`model_summary` is the ``twin model --json`` contract; :func:`comparison_markdown`
writes ``docs/model-comparison.md`` (``twin model --markdown``), the entry-by-entry
comparison of the derived model with the paper's eqs. 20–22, each difference split into
its causes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.controllers import design_lqr, discretize, printed_gain
from twin.identify import identified_model
from twin.model import AXES, PITCH, ROLL, LinearModel, derived_model, paper_model
from twin.params import Params
from twin.runlog import INPUT_NAMES, STATE_NAMES


def _eig_pairs(model: LinearModel) -> list[list[float]]:
    return [[float(e.real), float(e.imag)] for e in model.eig]


def _model_entry(model: LinearModel, params: Params, with_design: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"A": model.A.tolist(), "B": model.B.tolist(),
                           "eig": _eig_pairs(model)}
    if with_design:
        design = design_lqr(model, params)
        out["Phi"] = design.discrete.Phi.tolist()
        out["Gamma"] = design.discrete.Gamma.tolist()
        out["K"] = design.K.tolist()
    return out


def model_summary(params: Params | None = None, *, identify: bool = True) -> dict[str, Any]:
    """The ``twin model --json`` object: paper, derived and identified models."""
    params = params or Params()
    out: dict[str, Any] = {"states": list(STATE_NAMES), "inputs": list(INPUT_NAMES)}
    out["paper"] = _model_entry(paper_model(), params, True)
    out["paper"]["K_printed"] = printed_gain().tolist()
    out["derived"] = _model_entry(derived_model(params), params, True)
    if identify:
        out["identified"] = _model_entry(identified_model(params), params, False)
    return out


def format_tables(summary: dict[str, Any]) -> str:
    """Readable tables of :func:`model_summary`'s output."""
    lines: list[str] = []
    states, inputs = summary["states"], summary["inputs"]
    for name in ("paper", "derived", "identified"):
        if name not in summary:
            continue
        m = summary[name]
        lines.append(f"== {name} ==")
        lines.append(_matrix_text("A", m["A"], states, states))
        lines.append(_matrix_text("B", m["B"], states, inputs))
        eig = ", ".join(f"{re:+.3f}" + (f"{im:+.3f}j" if im else "") for re, im in m["eig"])
        lines.append(f"eig: {eig}")
        if "K" in m:
            lines.append(_matrix_text("K (DLQR, Bryson)", m["K"], inputs, states))
        if "K_printed" in m:
            lines.append(_matrix_text("K printed (eq. 38)", m["K_printed"], inputs, states))
        lines.append("")
    return "\n".join(lines)


def _matrix_text(title: str, mat: list[list[float]], rows: list[str], cols: list[str]) -> str:
    width = 12
    head = " " * 13 + "".join(f"{c[:width - 1]:>{width}}" for c in cols)
    body = [f"{r[:12]:<13}" + "".join(f"{v:>{width}.4f}" for v in row)
            for r, row in zip(rows, mat, strict=True)]
    return "\n".join([title, head, *body])


# --- the paper-vs-derived comparison -------------------------------------------------

_CAUSE_TEXT = {
    ("forces", "roll"): (
        "force model: eq. 14 puts -τr (and eq. 13 +Bvr θ̇r) on φ; with θr relative to the "
        "body the motor's virtual work is τr δθr only, so the consistent force on φ is 0"
    ),
    ("forces", "pitch"): (
        "force model: eq. 13 applies the wheel's viscous friction to θ̇w (ground speed); "
        "a joint's friction acts on the joint speed θ̇w − ψ̇"
    ),
    ("rim", "roll"): (
        "convex rim: the roll pivot rises to r, the gravity term drops by g M r "
        "(r = robot.rim_radius)"
    ),
    ("rim", "pitch"): "convex rim",
    ("residual", "roll"): (
        "the paper's own numbers: its roll entries imply a roll inertia I_φ larger than "
        "Table I gives (see 'Implied roll inertia')"
    ),
    ("residual", "pitch"): (
        "the paper's own numbers: eqs. 2-16 with Table I give these to 1-3 %; the "
        "residual is not traceable to a single parameter"
    ),
}


def comparison_markdown(params: Params | None = None, threshold: float = 0.005) -> str:
    """Markdown table: paper vs derived A, B, entry by entry, with each difference's causes.

    Four models separate the causes: *paper* (eqs. 20–22), *literal* (eqs. 2–16 with
    Table I, the paper's forces, knife-edge rim r = 0), *consistent r = 0*, and
    *derived* (consistent forces, the configured rim). A cause is listed when it moves
    the entry by more than ``threshold`` (relative to the paper's value).
    """
    params = params or Params()
    knife = params.replace({"robot.rim_radius": 1e-12})
    paper = paper_model()
    literal = derived_model(knife, "paper")
    consistent0 = derived_model(knife)
    derived = derived_model(params)

    def rel(x: float, ref: float) -> float:
        return (x - ref) / abs(ref) if ref else float("inf") if x else 0.0

    lines = [
        "# Derived model against the paper's A, B (eqs. 20–22)",
        "",
        "Generated by `twin model --markdown docs/model-comparison.md`; do not edit by hand.",
        "",
        f"Rim radius r = {params.robot.rim_radius} m. *literal*: eqs. 2–16 read literally "
        "(the paper's forces, knife-edge rim). *derived*: the physically consistent model "
        "the twin uses (docs/model.md).",
        "",
        "| matrix | entry | paper | literal | derived | literal vs paper | "
        "derived vs paper | causes |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    entries = [("A", i, j) for i in range(6) for j in range(6)]
    entries += [("B", i, j) for i in range(6) for j in range(2)]
    for mat, i, j in entries:
        block = ROLL if i in ROLL.indices else PITCH
        axis = block.name
        col_block = j in block.indices if mat == "A" else j == block.input_index
        if not col_block:
            continue
        vals = [getattr(m, mat)[i, j] for m in (paper, literal, consistent0, derived)]
        if all(abs(v) < 1e-9 for v in vals):
            continue
        if mat == "A" and STATE_NAMES[i] == block.angle:
            continue  # the kinematic row φ̇ = φ̇, ψ̇ = ψ̇
        p_, lit, c0, der = vals
        causes = []
        scale = abs(p_) if p_ else max(abs(lit), 1e-9)
        if abs(lit - p_) / scale > threshold:
            causes.append(_CAUSE_TEXT[("residual", axis)])
        if abs(c0 - lit) / scale > threshold:
            causes.append(_CAUSE_TEXT[("forces", axis)])
        if abs(der - c0) / scale > threshold:
            causes.append(_CAUSE_TEXT[("rim", axis)])
        col = STATE_NAMES[j] if mat == "A" else INPUT_NAMES[j]
        lines.append(
            f"| {mat} | {STATE_NAMES[i]} / {col} | {p_:.4f} | {lit:.4f} | {der:.4f} | "
            f"{100 * rel(lit, p_):+.1f} % | {100 * rel(der, p_):+.1f} % | "
            f"{'; '.join(causes) or 'agrees'} |"
        )
    rb = knife.robot
    masses = np.array([rb.wheel_mass, rb.body_mass, rb.rw_mass])
    h = rb.wheel_radius + np.array([0.0, rb.body_com_height, rb.rw_height])
    g_phi = rb.gravity * float(np.sum(masses * h))
    i_table = float(np.sum(masses * h**2) + rb.body_wheel_roll_inertia)
    a_roll_stiffness = paper.A[STATE_NAMES.index(ROLL.rate), STATE_NAMES.index(ROLL.angle)]
    i_implied = g_phi / a_roll_stiffness
    lines += [
        "",
        "## Implied roll inertia",
        "",
        f"The roll gravity stiffness from Table I is g Σ m_i h_i = {g_phi:.4f} N m/rad. "
        f"The paper's A_r[φ̇, φ] = {a_roll_stiffness:.4f} 1/s² implies a roll inertia about the "
        f"contact of {i_implied:.4f} kg m², where Table I gives "
        f"Σ m_i h_i² + J_bw = {i_table:.4f} kg m² ({100 * (i_implied / i_table - 1):+.1f} %).",
        "",
        "## Open-loop eigenvalues [1/s]",
        "",
        "| model | roll | pitch |",
        "|---|---|---|",
    ]
    for m in (paper, literal, derived):
        ev_r = np.sort(np.linalg.eigvals(m.axis("roll")[0]).real)
        ev_p = np.sort(np.linalg.eigvals(m.axis("pitch")[0]).real)
        lines.append(
            f"| {m.name if m is not literal else 'literal'} | "
            f"{', '.join(f'{v:.2f}' for v in ev_r)} | {', '.join(f'{v:.2f}' for v in ev_p)} |"
        )
    paper_design = design_lqr(paper, params)
    derived_design = design_lqr(derived, params)
    k_print = printed_gain()
    lines += [
        "",
        "## DLQR gains (Bryson Q of eq. 36 with exact values, R = I, Ts = 0.01 s)",
        "",
        "| gain | θ̇r | φ | φ̇ | θ̇w | ψ | ψ̇ |",
        "|---|---:|---:|---:|---:|---:|---:|",
        "| printed, eq. 38 | " + _gain_cells(k_print) + " |",
        "| DLQR on the paper's A, B | " + _gain_cells(paper_design.K) + " |",
        "| DLQR on the derived A, B | " + _gain_cells(derived_design.K) + " |",
        "",
        "Closed-loop spectral radius of Φ − Γ K (below 1 is stable), per axis:",
        "",
        "| plant \\ gain | printed | DLQR paper | DLQR derived |",
        "|---|---|---|---|",
    ]
    for plant in (paper, derived):
        d = discretize(plant, params.timing.control_dt)
        cells = []
        for k in (k_print, paper_design.K, derived_design.K):
            cl = d.Phi - d.Gamma @ k
            rr, rp = (np.max(np.abs(np.linalg.eigvals(cl[np.ix_(ax.indices, ax.indices)])))
                      for ax in AXES.values())
            cells.append(f"roll {rr:.4f}, pitch {rp:.4f}")
        lines.append(f"| {plant.name} | " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)


def _gain_cells(k: np.ndarray) -> str:
    """Each state's gain from its own axis's input, in state order."""
    row = {j: ax.input_index for ax in AXES.values() for j in ax.indices}
    return " | ".join(f"{k[row[j], j]:.4f}" for j in range(len(STATE_NAMES)))
