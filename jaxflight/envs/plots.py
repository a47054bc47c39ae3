"""PNG comparison of two evaluation rollouts (a policy against the PID autopilot); matplotlib Agg."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_comparison(first, second, path, *, labels=("PPO policy", "PID autopilot"), title: str = "",
                    lanes: int = 4) -> Path:
    """Errors, controls and reward against time for the first ``lanes`` episodes of two ``Evaluation``s.

    Both must come from ``evaluate(..., record=True)`` with the same key (same
    episodes). Steps after a lane's termination are not drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [k for k in ("altitude_error", "heading_error_deg", "airspeed_error", "distance")
              if k in first.trajectory] + ["throttle", "elevator", "aileron", "reward"]
    units = {"altitude_error": "|altitude error| [m]", "heading_error_deg": "|heading error| [deg]",
             "airspeed_error": "|airspeed error| [m/s]", "distance": "distance to waypoint [m]",
             "throttle": "throttle [0, 1]", "elevator": "elevator [-1, 1]", "aileron": "aileron [-1, 1]",
             "reward": "reward per step"}
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.0 * len(panels)), sharex=True)
    for ev, label, color in ((first, labels[0], "C0"), (second, labels[1], "C3")):
        tr = {k: np.asarray(v) for k, v in ev.trajectory.items()}
        n = min(lanes, tr["time"].shape[0])
        for ax, key in zip(axes, panels):
            for lane in range(n):
                y = np.where(tr["alive"][lane], tr[key][lane], np.nan)
                ax.plot(tr["time"][lane], y, color=color, lw=0.9, alpha=0.8,
                        label=f"{label} (return {float(np.mean(np.asarray(ev.returns))):.1f})" if lane == 0 else None)
            ax.set_ylabel(units[key], fontsize=8)
            ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or "evaluation rollouts")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
