"""Week 4, worked solution: one step of notebook 07's closed-loop controller.

The controller measures the shape q_k = (λ, κ) reached under the pressures
p_k = (p1, p23) and corrects them with the map's local Jacobian
J = ∂(λ, κ)/∂(p1, p23) (``SOM.jacobian``, physical units: mm/kPa and 1/(mm kPa)).
The step is computed in the map's scaled units, where λ, κ and the pressures are
all of order 1: p_scale and q_scale are the ranges of (p1, p23) and (λ, κ) that
the map was trained on.
"""

import numpy as np


def error_pct(target, measured, span):
    """e = 100 |q̄ - q| / span per coordinate: the error in % of each coordinate's range."""
    return 100.0 * np.abs(np.asarray(target) - np.asarray(measured)) / np.asarray(span)


def scaled_jacobian(jacobian, p_scale, q_scale):
    """J in scaled units: J̃_ab = J_ab p_scale_b / q_scale_a (q̃ = q / q_scale, p̃ = p / p_scale)."""
    return np.asarray(jacobian) * np.asarray(p_scale)[np.newaxis, :] / np.asarray(q_scale)[:, None]


def damped_step(jacobian, target, measured, p_scale, q_scale, damping):
    """The damped least-squares correction, in kPa.

    With J̃ the scaled Jacobian and ẽ = (q̄ - q_k) / q_scale the scaled error,

        Δp̃ = (J̃ᵀ J̃ + ρ I)⁻¹ J̃ᵀ ẽ,   Δp = p_scale Δp̃.

    ρ (``damping``) keeps the step bounded where J̃ is nearly singular.
    """
    j = scaled_jacobian(jacobian, p_scale, q_scale)
    e = (np.asarray(target) - np.asarray(measured)) / np.asarray(q_scale)
    normal = j.T @ j + damping * np.eye(j.shape[1])
    return np.linalg.solve(normal, j.T @ e) * np.asarray(p_scale)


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
    """p_{k+1} = clip(p_k + limit(g Δp), 0, p_max).

    g is the gain (< 1: under-relaxed); limit(v) scales v down to length
    ``max_step_kpa`` when ||v|| is longer (its direction kept); the clip keeps
    every pressure within [0, ``max_pressure_kpa``].
    """
    step = gain * damped_step(jacobian, target, measured, p_scale, q_scale, damping)
    length = np.linalg.norm(step)
    if length > max_step_kpa:
        step = step * (max_step_kpa / length)
    return np.clip(np.asarray(pressures, dtype=float) + step, 0.0, max_pressure_kpa)
