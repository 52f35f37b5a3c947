"""Figures of notebooks 06 and 07 on a lab's recorded dataset, their axes from its schema.

Every axis that shows a column of the data is labelled by
:func:`pdmap.drawing.figures.axis_label` (a curvature stored in 1/mm drawn in 1/m), so a
lab's own columns (a tip position in mm, marker coordinates) read as what they are.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from pdmap.acquisition.schema import Schema
from pdmap.analysis.recorded import ROLES, ControlSteps, DriftReport
from pdmap.drawing.figures import axis_label

#: Shape columns drawn by :func:`control_steps_figure`, at most (one panel each).
MAX_SHAPE_PANELS = 4


def drawn_columns(schema: Schema) -> tuple[str, str]:
    """The two columns :func:`drift_figure` draws the samples over: the first two shape
    columns, or the shape column and the first pressure."""
    names = [*schema.shape, *schema.pressures, *schema.names]
    first = names[0]
    second = next(n for n in names if n != first) if len(schema) > 1 else first
    return first, second


def drift_figure(report: DriftReport, X: ArrayLike, schema: Schema) -> Figure:
    """Left: the drift signal along the recorded samples, by role, with the alarms and the
    threshold. Right: every sample over two of the data's columns (:func:`drawn_columns`),
    coloured by its quantization error."""
    X = np.asarray(X, dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.0))
    index = np.arange(len(X))
    for role, colour in zip(ROLES, ("0.6", "C0", "C1"), strict=True):
        mine = report.roles == role
        axes[0].plot(index[mine], report.signal[mine], ".", ms=2, color=colour, label=role)
    alarm = report.alarm
    axes[0].plot(index[alarm], report.signal[alarm], "x", ms=3, color="C3", label="alarm on")
    axes[0].axhline(report.threshold, color="C3", ls="--", label="threshold")
    axes[0].set(
        xlabel="sample, in recorded order",
        ylabel="median QE over the window",
        yscale="log",
        title="drift signal over the recorded runs",
    )
    axes[0].legend(fontsize=6, ncol=2)
    x_name, y_name = drawn_columns(schema)
    (x_label, x_factor), (y_label, y_factor) = (
        axis_label(schema[x_name]),
        axis_label(schema[y_name]),
    )
    points = axes[1].scatter(
        x_factor * schema.take(X, x_name),
        y_factor * schema.take(X, y_name),
        c=report.errors,
        s=4,
        cmap="magma_r",
    )
    axes[1].set(xlabel=x_label, ylabel=y_label, title="quantization error of each sample")
    fig.colorbar(points, ax=axes[1], label="QE (scaled units)")
    return fig


def control_steps_figure(steps: ControlSteps, schema: Schema, step_samples: int) -> Figure:
    """One panel per shape column (at most :data:`MAX_SHAPE_PANELS`): the change the map's
    Jacobian predicts, J Δp, against the measured change over ``step_samples`` samples; a
    last panel: the feedforward's pressures against the recorded ones, per pressure column."""
    shown = steps.shape[:MAX_SHAPE_PANELS]
    fig, axes = plt.subplots(1, len(shown) + 1, figsize=(3.0 * (len(shown) + 1), 3.0))
    for k, (ax, name) in enumerate(zip(axes, shown, strict=False)):
        label, factor = axis_label(schema[name])
        measured, predicted = factor * steps.measured_dq[:, k], factor * steps.jacobian_dq[:, k]
        reach = max(np.abs(measured).max(initial=0.0), np.abs(predicted).max(initial=0.0), 1e-9)
        ax.plot(measured, predicted, ".", ms=3)
        ax.plot([-reach, reach], [-reach, reach], "k--", lw=0.8)
        ax.set(
            xlabel=f"measured change, {label}",
            ylabel=f"J Δp, {label}",
            title=f"local Jacobian over {step_samples} samples",
        )
        ax.title.set_fontsize(7)
    ax = axes[-1]
    top = 0.0
    for k, name in enumerate(steps.pressures):
        label, factor = axis_label(schema[name])
        recorded = factor * steps.recorded_p[:, k]
        ax.plot(recorded, factor * steps.feedforward_p[:, k], ".", ms=3, color=f"C{k}", label=label)
        top = max(top, float(np.nanmax(recorded, initial=0.0)))
    ax.plot([0.0, top], [0.0, top], "k--", lw=0.8)
    unit = axis_label(schema[steps.pressures[0]])[0].rpartition("[")[2].rstrip("]")
    ax.set(
        xlabel=f"recorded pressure [{unit}]",
        ylabel=f"the map's feedforward [{unit}]",
        title="feedforward on held-out shapes",
    )
    ax.title.set_fontsize(7)
    ax.legend(fontsize=6)
    return fig
