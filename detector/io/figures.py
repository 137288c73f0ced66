"""matplotlib figures of an episode, matching the paper's Figures 1, 2 and 4-11.

A contact-free episode gets the paper's contact-free numbers (4-7), one with pushes the collision
numbers (8-11):

========================================  ===========  ===========
content                                   contact-free  collision
========================================  ===========  ===========
desired end-effector p, p_dot, p_ddot      1            1
external force and torque                  -            2
joint and end-effector positions          4            8
joint velocities and accelerations        5            9
adapted parameters X_hat (each detector)  6            10
residuals with thresholds                 7            11
========================================  ===========  ===========
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files, never to a screen

import matplotlib.pyplot as plt

from detector.control.trajectory import sample_path
from detector.episode.run import EpisodeResult

__all__ = ["write_figures", "residuals_figure"]

_JOINT_COLORS = ("tab:blue", "tab:orange", "tab:green")
_AXES = ("x", "y", "z")
_EVERY = 10  # plot every 10th sample: 4000 points over 40 s is plenty for a figure


def _shade_pushes(ax: plt.Axes, result: EpisodeResult) -> None:
    for i, push in enumerate(result.config.pushes):
        ax.axvspan(push.onset_s, push.end_s, color="tab:red", alpha=0.12, label="push" if i == 0 else None)


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(result: EpisodeResult, out_dir: str | Path, title: str = "") -> list[Path]:
    """Write the figures of ``result`` as PNGs into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    collision = bool(result.config.pushes)
    num = lambda contact_free, hit: hit if collision else contact_free  # noqa: E731
    s = slice(None, None, _EVERY)
    t = result.t[s]
    written = []
    suffix = f" - {title}" if title else ""

    # Figure 1: the desired end-effector motion.
    path_rows = sample_path(result.config.path, result.t)[s]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, (lo, label, unit) in zip(
        axes, ((0, "position", "m"), (3, "velocity", "m/s"), (6, "acceleration", "m/s$^2$")), strict=True
    ):
        for k in range(3):
            ax.plot(t, path_rows[:, lo + k], label=_AXES[k])
        ax.set_ylabel(f"{label} [{unit}]")
        ax.legend(loc="upper right", ncol=3)
        ax.grid(alpha=0.3)
    axes[0].set_title(f"Desired end-effector motion (paper Fig. 1){suffix}")
    axes[-1].set_xlabel("time [s]")
    written.append(_save(fig, out_dir / "fig01_desired_ee.png"))

    # Figure 2: the external force and the torque it causes.
    if collision:
        fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        for k in range(3):
            axes[0].plot(t, result.force[s, k], label=f"$F_{_AXES[k]}$")
            axes[1].plot(t, result.tau_ext[s, k], color=_JOINT_COLORS[k], label=f"joint {k + 1}")
        axes[0].set_ylabel("force [N]")
        axes[1].set_ylabel(r"$\tau_{ext} = J^T F$ [N m]")
        for ax in axes:
            ax.legend(loc="upper right", ncol=3)
            ax.grid(alpha=0.3)
        axes[0].set_title(f"External force at the end-effector and joint torque (paper Fig. 2){suffix}")
        axes[-1].set_xlabel("time [s]")
        written.append(_save(fig, out_dir / "fig02_external_force.png"))

    # Figures 4/8: joint and end-effector positions.
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for k in range(3):
        axes[0].plot(t, result.q[s, k], color=_JOINT_COLORS[k], label=f"q{k + 1}")
        axes[0].plot(t, result.q_des[s, k], color=_JOINT_COLORS[k], ls="--", lw=1, label=f"q{k + 1} desired")
        axes[1].plot(t, result.ee[s, k], color=_JOINT_COLORS[k], label=_AXES[k])
        axes[1].plot(t, result.ee_des[s, k], color=_JOINT_COLORS[k], ls="--", lw=1, label=f"{_AXES[k]} desired")
    axes[0].set_ylabel("joint position [rad]")
    axes[1].set_ylabel("end-effector position [m]")
    n = num(4, 8)
    axes[0].set_title(f"(a) joints (paper Fig. {n}a)")
    axes[1].set_title(f"(b) end-effector (paper Fig. {n}b)")
    for ax in axes:
        _shade_pushes(ax, result)
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=7, ncol=2, loc="upper right")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Actual (solid) and desired (dashed) positions{suffix}")
    written.append(_save(fig, out_dir / f"fig{n:02d}_positions.png"))

    # Figures 5/9: joint velocities and accelerations.
    qdd = result.qdd
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for k in range(3):
        axes[0].plot(t, result.qd[s, k], color=_JOINT_COLORS[k], label=f"joint {k + 1}")
        axes[0].plot(t, result.qd_des[s, k], color=_JOINT_COLORS[k], ls="--", lw=1)
        axes[1].plot(t, qdd[s, k], color=_JOINT_COLORS[k], label=f"joint {k + 1}")
        axes[1].plot(t, result.qdd_des[s, k], color=_JOINT_COLORS[k], ls="--", lw=1)
    n = num(5, 9)
    axes[0].set_ylabel("joint velocity [rad/s]")
    axes[1].set_ylabel("joint acceleration [rad/s$^2$]")
    axes[0].set_title(f"(a) velocities (paper Fig. {n}a)")
    axes[1].set_title(f"(b) accelerations (paper Fig. {n}b)")
    for ax in axes:
        _shade_pushes(ax, result)
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Actual (solid) and desired (dashed){suffix}")
    written.append(_save(fig, out_dir / f"fig{n:02d}_velocities_accelerations.png"))

    # Figures 6/10: the adapted parameters of each adaptive detector.
    n = num(6, 10)
    for name, trace in result.detectors.items():
        if trace.parameters is None:
            continue
        t_x = trace.parameters_t
        ds = slice(None, None, max(1, len(t_x) // 4000))
        # One panel per link (the digit in each base parameter's name), so that no two lines of a panel
        # share a colour and each legend stays short.
        groups: dict[str, list[int]] = {}
        for b, label in enumerate(trace.base_names):
            groups.setdefault(next((c for c in label if c.isdigit()), "other"), []).append(b)
        fig, axes = plt.subplots(len(groups), 1, figsize=(10, 2.6 * len(groups)), sharex=True, squeeze=False)
        for ax, (link, members) in zip(axes[:, 0], groups.items(), strict=True):
            colors = plt.get_cmap("tab10" if len(members) <= 10 else "tab20")
            for c, b in enumerate(members):
                ax.plot(
                    t_x[ds], trace.parameters[ds, b], lw=1, color=colors(c), label=f"x{b + 1} {trace.base_names[b]}"
                )
            _shade_pushes(ax, result)
            ax.set_ylabel(r"$\hat X$" + (f", link {link}" if link != "other" else ""))
            ax.legend(fontsize=8, ncol=1, loc="center left", bbox_to_anchor=(1.0, 0.5))
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        axes[0, 0].set_title(f"Adapted base parameters, detector '{name}' (paper Fig. {n}){suffix}")
        written.append(_save(fig, out_dir / f"fig{n:02d}_parameters_{name}.png"))

    # Figures 7/11: residuals with thresholds, push windows shaded, the true torque for reference.
    n = num(7, 11)
    written.append(residuals_figure(result, out_dir / f"fig{n:02d}_residuals.png", f"paper Fig. {n}{suffix}"))
    return written


def residuals_figure(result: EpisodeResult, path: str | Path, caption: str, marks: tuple[float, ...] = ()) -> Path:
    """Each detector's residuals (solid) with thresholds (dashed), the true tau_ext (dotted), push windows
    shaded, collision events and the times in ``marks`` (changes of the arm) as vertical lines."""
    s = slice(None, None, _EVERY)
    t = result.t[s]
    collision = bool(result.config.pushes)
    names = list(result.detectors)
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.6 * max(1, len(names))), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        trace = result.detectors[name]
        ds = slice(None, None, max(1, len(trace.t) // 4000))
        for k in range(3):
            ax.plot(trace.t[ds], trace.residual[ds, k], color=_JOINT_COLORS[k], label=f"r{k + 1}")
            if collision:
                ax.plot(t, result.tau_ext[s, k], color=_JOINT_COLORS[k], ls=":", lw=1)
            thr = trace.spec.thresholds[k]
            ax.axhline(thr, color=_JOINT_COLORS[k], ls="--", lw=0.8)
            ax.axhline(-thr, color=_JOINT_COLORS[k], ls="--", lw=0.8)
        _shade_pushes(ax, result)
        for event in trace.metrics.events:
            ax.axvline(event.onset_s, color="k", lw=0.6, alpha=0.5)
        for mark in marks:
            ax.axvline(mark, color="tab:purple", lw=1.5, ls="-.", label="change" if mark == marks[0] else None)
        if trace.diverged_at_s is not None:
            ax.axvline(trace.diverged_at_s, color="tab:red", lw=1.5, label="diverged")
        ax.set_ylabel(f"{name}\nr [N m]")
        ax.legend(fontsize=8, ncol=5, loc="upper right")
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(f"Residuals (solid), thresholds (dashed), true tau_ext (dotted) ({caption})", fontsize=10)
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, Path(path))
