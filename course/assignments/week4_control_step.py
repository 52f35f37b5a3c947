"""Week 4 assignment: one step of notebook 07's closed-loop controller.

Implement every function below with NumPy only (do not import pdmap), then check your
work from the repository root:

    .venv/bin/python course/check.py week4 course/assignments/week4_control_step.py

The checks compare you with ``pdmap.control.MapController`` on a trained map.

The controller has applied the pressures p_k = (p1, p23) [kPa] and measured the shape
q_k = (λ, κ) [mm, 1/mm]; the target is q̄. The map gives its local Jacobian
J = ∂(λ, κ)/∂(p1, p23) at p_k (``SOM.jacobian``: rows λ, κ; columns p1, p23; physical
units). The step is computed in the map's scaled units, where λ, κ and the pressures are
all of order 1: ``p_scale`` and ``q_scale`` are the ranges of (p1, p23) and of (λ, κ) the
map was trained on (``SOM.scale_``), p̃ = p / p_scale and q̃ = q / q_scale.
"""

import numpy as np  # noqa: F401 (yours to use)


def error_pct(target, measured, span):
    """The controller's error measure: e = 100 |q̄ - q| / span per coordinate, in %."""
    raise NotImplementedError


def scaled_jacobian(jacobian, p_scale, q_scale):
    """J in scaled units, a 2x2 array: J̃_ab = J_ab p_scale_b / q_scale_a."""
    raise NotImplementedError


def damped_step(jacobian, target, measured, p_scale, q_scale, damping):
    """The damped least-squares correction Δp [kPa], shape ``(2,)``.

    With J̃ the scaled Jacobian and ẽ = (q̄ - q_k) / q_scale the scaled error,

        Δp̃ = (J̃ᵀ J̃ + ρ I)⁻¹ J̃ᵀ ẽ,    Δp = p_scale Δp̃     (ρ = ``damping``).

    Hint: solve the 2x2 linear system rather than forming the inverse.
    """
    raise NotImplementedError


def next_pressures(
    pressures,
    jacobian,
    target,
    measured,
    p_scale,
    q_scale,
    damping,
    gain,
    max_step_kpa,
    max_pressure_kpa,
):
    """The next pressures: p_{k+1} = clip(p_k + limit(g Δp), 0, p_max).

    g is the ``gain`` (< 1: the step is under-relaxed); limit(v) scales the step down
    to length ``max_step_kpa`` when ||v|| is longer, keeping its direction; the clip
    keeps each pressure within [0, ``max_pressure_kpa``]. Return ``(2,)``.
    """
    raise NotImplementedError
