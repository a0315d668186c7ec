"""Figures mirroring the paper's: excitation trajectory (Fig. 1-like), measured vs
predicted torque (validation), observer estimates for several tunings. Arrays in, a
matplotlib Figure out; no algorithm is imported here."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, *, overwrite: bool = False, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` atomically (format from the extension, PNG when none) and close
    it; an existing file is replaced only with ``overwrite`` (else OutputExistsError)."""
    from ..io.atomic import atomic_path

    path = Path(path)
    try:
        with atomic_path(path, overwrite) as tmp:  # the temporary name has no extension: say the format
            fig.savefig(tmp, format=(path.suffix.lstrip(".") or "png").lower(), dpi=dpi)
    finally:
        _plt().close(fig)
    return path


def _grid(n: int, title: str, sharex=True):
    plt = _plt()
    cols = 2 if n > 3 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(11, 1.9 * rows + 0.6), sharex=sharex, squeeze=False)
    fig.suptitle(title)
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def trajectory_figure(t, q, qd, qdd=None, title="Exciting trajectory (eq. 4)"):
    """Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2) over time (s)."""
    plt = _plt()
    k = 3 if qdd is not None else 2
    fig, axes = plt.subplots(k, 1, figsize=(11, 2.3 * k), sharex=True)
    for data, ax, lab in zip((q, qd, qdd), axes, ("q, rad", "qd, rad/s", "qdd, rad/s²")):
        ax.plot(t, data, lw=0.8)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend([f"joint {j + 1}" for j in range(np.shape(q)[1])], ncol=7, fontsize=7, loc="upper right")
    axes[-1].set_xlabel("t, s")
    fig.suptitle(title)
    return fig


def torque_comparison_figure(t, measured, predicted, labels=("measured", "predicted"),
                             title="Measured vs predicted joint torque"):
    """Per joint: measured and model-predicted torque, N*m."""
    n = np.shape(measured)[1]
    fig, axes = _grid(n, title)
    for j, ax in enumerate(axes):
        ax.plot(t, measured[:, j], lw=0.6, label=labels[0], color="0.5")
        ax.plot(t, predicted[:, j], lw=0.8, label=labels[1], color="C3")
        ax.set_ylabel(f"τ{j + 1}, N·m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    for ax in axes[-2:]:
        ax.set_xlabel("t, s")
    return fig


def estimates_figure(t, estimates: dict, truth=None, title="Disturbance estimates", joints=None):
    """Per joint: several observers' tau_d (N*m) and, if known, the true external torque."""
    first = next(iter(estimates.values()))
    n = np.shape(first)[1]
    joints = range(n) if joints is None else joints
    joints = list(joints)
    fig, axes = _grid(len(joints), title)
    for ax, j in zip(axes, joints):
        if truth is not None:
            ax.plot(t, truth[:, j], color="k", lw=1.2, label="true τ_ext")
        for name, est in estimates.items():
            ax.plot(t, est[:, j], lw=0.8, label=name)
        ax.set_ylabel(f"τd{j + 1}, N·m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    for ax in axes[-2:]:
        ax.set_xlabel("t, s")
    return fig


def torque_overlay_figure(t, measured, predicted: dict, title="Measured vs predicted joint torque"):
    """Per joint: the measured torque and several models' predictions (``predicted``: label ->
    (N, n) N*m) overlaid, so models compared on one run share one panel per joint."""
    n = np.shape(measured)[1]
    fig, axes = _grid(n, title)
    for j, ax in enumerate(axes):
        ax.plot(t, measured[:, j], lw=0.6, label="measured", color="0.5")
        for k, (name, pred) in enumerate(predicted.items()):
            ax.plot(t, pred[:, j], lw=0.8, label=name, color=f"C{(k + 3) % 10}", zorder=3 + len(predicted) - k)
        ax.set_ylabel(f"τ{j + 1}, N·m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    for ax in axes[-2:]:
        ax.set_xlabel("t, s")
    return fig


def residual_figure(t, residuals: dict, title="Torque residual (predicted - measured)"):
    """Per joint: each model's residual (``residuals``: label -> (N, n) N*m), labelled with its
    RMS per joint."""
    first = next(iter(residuals.values()))
    n = np.shape(first)[1]
    fig, axes = _grid(n, title)
    for j, ax in enumerate(axes):
        for k, (name, r) in enumerate(residuals.items()):
            rms = float(np.sqrt(np.mean(np.asarray(r)[:, j] ** 2)))
            ax.plot(t, r[:, j], lw=0.6, color=f"C{(k + 3) % 10}", label=f"{name} (RMS {rms:.3g})",
                    zorder=3 + len(residuals) - k)  # the first (the report's) model on top
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"Δτ{j + 1}, N·m")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[-2:]:
        ax.set_xlabel("t, s")
    return fig


def friction_figure(qd, friction: dict, title="Joint friction F(qd) (eq. 1)"):
    """Per joint: friction torque (N*m) against joint velocity (rad/s). ``qd`` (M, n): each
    column a velocity grid of its joint; ``friction``: label -> (M, n) F evaluated on it."""
    qd = np.asarray(qd, float)
    n = qd.shape[1]
    fig, axes = _grid(n, title, sharex=False)
    for j, ax in enumerate(axes):
        for k, (name, f) in enumerate(friction.items()):
            ax.plot(qd[:, j], np.asarray(f)[:, j], lw=1.0, color=f"C{(k + 3) % 10}", label=name)
        ax.axhline(0.0, color="k", lw=0.4)
        ax.axvline(0.0, color="k", lw=0.4)
        ax.set_ylabel(f"F{j + 1}, N·m")
        ax.set_xlabel(f"qd{j + 1}, rad/s")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout(rect=(0, 0, 1, 0.96))  # each panel has its own velocity axis: room for its label
    return fig
