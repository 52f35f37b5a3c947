"""Explanatory drawings for the overview notebook: the data flow and the sign convention."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch

from pdmap.physics import kinematics

#: The data flow, left to right: (label, notebook that makes it).
FLOW = (
    ("babbling schedule\nslow pressure ramps", "02"),
    ("rig\nsimulated | lab", "02"),
    ("session recording\ndata/raw/<name>/\n.db3 + pressure log", "02"),
    ("vision\nframe → λ, κ", "02"),
    ("dataset x^k\np1, p23, λ, κ", "02"),
    ("SOM\nlattice of weights", "03"),
    ("figures, tables\nresults/", "04-07"),
)


def data_flow(ax) -> None:
    """Boxes for each stage of :data:`FLOW` with arrows, and the Rerun log underneath."""
    ax.set_axis_off()
    n = len(FLOW)
    for k, (label, notebook) in enumerate(FLOW):
        x = k * 1.45
        ax.add_patch(
            FancyBboxPatch((x, 0), 1.2, 0.9, boxstyle="round,pad=0.03", fc="#eef3fb", ec="#3b6fb6")
        )
        ax.text(x + 0.6, 0.45, label, ha="center", va="center", fontsize=6.5)
        ax.text(
            x + 0.6,
            -0.12,
            f"notebook {notebook}",
            ha="center",
            va="top",
            fontsize=5.5,
            color="0.35",
        )
        if k < n - 1:
            ax.add_patch(
                FancyArrowPatch(
                    (x + 1.22, 0.45), (x + 1.43, 0.45), arrowstyle="-|>", mutation_scale=8
                )
            )
    ax.add_patch(
        FancyBboxPatch(
            (1.45, -0.95),
            5 * 1.45 - 0.25,
            0.45,
            boxstyle="round,pad=0.03",
            fc="#fdf1e6",
            ec="#e08a2c",
        )
    )
    ax.text(
        1.45 + (5 * 1.45 - 0.25) / 2,
        -0.72,
        "Rerun log (.rrd): camera frames, backbone, p(t), q(t), the lattice and control",
        ha="center",
        va="center",
        fontsize=6.5,
    )
    ax.set(xlim=(-0.1, n * 1.45), ylim=(-1.05, 1.0))


def cross_section(ax, offset_mm: float = 8.5, radius_mm: float = 15.0) -> None:
    """The segment seen from its tip: chambers at 0°, 120°, 240°, the angle ψ and the
    bending directions R (κ > 0, away from chamber 1) and L (κ < 0)."""
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.add_patch(Circle((0, 0), radius_mm, fc="#f6d2b0", ec="#c8702c"))
    for i, phi in enumerate(kinematics.CHAMBER_ANGLES_RAD):
        c = offset_mm * np.array([np.cos(phi), np.sin(phi)])
        ax.add_patch(Circle(c, 4.5, fc="white", ec="#c8702c"))
        ax.text(*c, f"{i + 1}", ha="center", va="center", fontsize=8, weight="bold")
        label_at = (radius_mm + 3.5) * c / offset_mm
        ax.text(*label_at, f"{np.degrees(phi):.0f}°", ha="center", va="center", fontsize=6)
    ax.annotate(
        "", xy=(radius_mm + 6, 0), xytext=(0, 0), arrowprops={"arrowstyle": "->", "lw": 0.8}
    )
    ax.text(radius_mm + 7, 0, "x", va="center", fontsize=7)
    psi = np.radians(35)
    ax.annotate(
        "",
        xy=(13 * np.cos(psi), 13 * np.sin(psi)),
        xytext=(0, 0),
        arrowprops={"arrowstyle": "->", "lw": 0.8, "color": "0.3"},
    )
    arc = np.linspace(0, psi, 20)
    ax.plot(6 * np.cos(arc), 6 * np.sin(arc), color="0.3", lw=0.8)
    ax.text(7.5 * np.cos(psi / 2), 7.5 * np.sin(psi / 2), "ψ", fontsize=7, color="0.3")
    for sign, colour, label, y in (
        (-1, "#c8453b", "R: κ > 0\n(p1 alone)", -4.0),
        (1, "#3b6fb6", "L: κ < 0\n(p23 alone)", -10.0),
    ):
        ax.annotate(
            "",
            xy=(sign * (radius_mm + 12), y),
            xytext=(sign * (radius_mm + 1), y),
            arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.5},
        )
        ax.text(
            sign * (radius_mm + 8),
            y + 5.5,
            label,
            color=colour,
            fontsize=6.5,
            ha="center",
            va="center",
        )
    ax.set(xlim=(-radius_mm - 16, radius_mm + 16), ylim=(-radius_mm - 6, radius_mm + 6))
    ax.set_title("cross-section from the tip: the segment bends towards ψ", fontsize=7)


def camera_view(ax, length_mm: float = 130.0, kappa_per_mm: float = 0.007) -> None:
    """The hanging robot as the camera sees it: base at the top, R and L on the sides
    the camera frames and every pdmap figure draw them."""
    ax.set_aspect("equal")
    ax.grid(False)
    for kappa, colour, name in (
        (kappa_per_mm, "#c8453b", "R (κ > 0)"),
        (0.0, "0.4", "C (κ = 0)"),
        (-kappa_per_mm, "#3b6fb6", "L (κ < 0)"),
    ):
        xz = kinematics.planar_backbone(length_mm, kappa)
        ax.plot(xz[:, 0], -xz[:, 1], color=colour, lw=3, label=name, solid_capstyle="round")
        ax.plot(xz[-1, 0], -xz[-1, 1], "o", color="#3cc828", ms=5)
    ax.plot([-25, 25], [0, 0], color="0.2", lw=5)
    ax.text(0, 6, "base (mount)", ha="center", fontsize=6.5)
    ax.text(-70, -150, "chamber 1 side →", fontsize=6, color="0.3")
    ax.set(
        xlim=(-80, 80), ylim=(-160, 15), xlabel="image x: chamber 1 is on the right (+x)", yticks=[]
    )
    ax.legend(fontsize=6, loc="lower right")
    ax.set_title("camera view: R bends to the image's left, L to its right", fontsize=7)


def overview_figures() -> tuple[plt.Figure, plt.Figure]:
    """The data-flow figure and the sign-convention figure of notebook 00."""
    flow, ax = plt.subplots(figsize=(10.0, 2.3))
    data_flow(ax)
    signs, axes = plt.subplots(1, 2, figsize=(8.0, 3.4))
    cross_section(axes[0])
    camera_view(axes[1])
    return flow, signs
