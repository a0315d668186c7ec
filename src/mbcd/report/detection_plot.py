"""Figure like the paper's Figures 7 and 8: disturbance estimates with threshold bands and
detection markers. Takes arrays and results only (imports no algorithm)."""
from __future__ import annotations

import numpy as np


def plot_detection(t, estimates: dict, bounds: dict | None = None, events: dict | None = None, *,
                   collision=None, joints=None, path=None, overwrite: bool = False,
                   title: str | None = None):
    """Draw one panel per joint.

    ``t`` (N,) s; ``estimates``: label -> tau_d (N, n) N*m (e.g. {"NDOB beta=30": ...});
    ``bounds``: label -> (lower, upper), each (n,) or (N, n) N*m, drawn dashed in the colour of
    the estimate with the same label; ``events``: label -> list of event times (s) or
    (time, joint) pairs, drawn as markers; ``collision`` (N,) bool shades the true contact;
    ``joints``: 0-based joints to draw (default all). Saves to ``path`` when given (atomically;
    an existing file only with ``overwrite``; the figure is then closed) and returns the
    matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    t = np.asarray(t, float).reshape(-1)
    labels = list(estimates)
    n = np.atleast_2d(np.asarray(estimates[labels[0]])).shape[1]
    joints = list(range(n)) if joints is None else list(joints)
    fig, axes = plt.subplots(len(joints), 1, sharex=True, figsize=(8, 1.9 * len(joints) + 0.6), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for r, j in enumerate(joints):
        ax = axes[r, 0]
        if collision is not None:
            c = np.asarray(collision, bool)
            ax.fill_between(t, 0, 1, where=c, transform=ax.get_xaxis_transform(), color="0.85", step="mid",
                            label="true contact" if r == 0 else None)
        for k, lab in enumerate(labels):
            col = colors[k % len(colors)]
            x = np.atleast_2d(np.asarray(estimates[lab], float))
            ax.plot(t, x[:, j], color=col, lw=1.0, label=lab if r == 0 else None)
            if bounds and lab in bounds:
                lo, up = (np.asarray(b, float) for b in bounds[lab])
                for b in (lo, up):
                    y = b[:, j] if b.ndim == 2 else np.full(t.size, b[j])
                    ax.plot(t, y, color=col, ls="--", lw=0.8)
            for ev in (events or {}).get(lab, []):
                te, je = (ev, None) if np.isscalar(ev) else (ev[0], ev[1])
                if je is None or je == j:
                    ax.axvline(te, color=col, ls=":", lw=1.0)
                    kk = int(np.clip(np.searchsorted(t, te), 0, t.size - 1))
                    ax.plot([te], [x[kk, j]], marker="o", color=col, ms=5)
        ax.set_ylabel(f"tau_d{j + 1}, N·m")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t, s")
    axes[0, 0].legend(loc="upper right", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        from .figures import save_figure

        save_figure(fig, path, overwrite=overwrite)
    return fig
