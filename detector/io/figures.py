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

Per joint, an arm of up to :data:`COMPACT_JOINTS` joints (the paper's 3R) gets the paper's layout, every
joint as a line of one panel; a larger one gets a panel per joint (and per detector for the residuals), so
that a 7-joint arm's figures stay readable.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files, never to a screen

import matplotlib.pyplot as plt
import numpy as np

from detector.control.trajectory import sample_path
from detector.episode.run import DetectorTrace, EpisodeResult
from detector.robot.description import EE

__all__ = ["write_figures", "residuals_figure", "COMPACT_JOINTS"]

COMPACT_JOINTS = 3
"""Arms of up to this many joints draw all joints in one panel (the paper's figures); larger ones a panel each."""

_AXES = ("x", "y", "z")
_EVERY = 10  # plot every 10th sample: 4000 points over 40 s is plenty for a figure


def _joint_color(k: int, n: int) -> tuple[float, ...]:
    """Joint k's colour (0-based): tab10's blue, orange, green ... as the paper's 3R figures; tab20 past 10."""
    return plt.get_cmap("tab10" if n <= 10 else "tab20")(k % (10 if n <= 10 else 20))


def _n_joints(result: EpisodeResult) -> int:
    return result.q.shape[1]


def _joint_grid(n: int, extra: int = 0, ncols: int = 2, height: float = 2.1) -> tuple[plt.Figure, list[plt.Axes]]:
    """A figure of ``n + extra`` small panels, ``ncols`` across, sharing the time axis."""
    rows = -(-(n + extra) // ncols)
    fig, axes = plt.subplots(rows, ncols, figsize=(12, height * rows + 0.8), sharex=True, squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n + extra :]:
        ax.set_visible(False)
    for ax in flat[(rows - 1) * ncols :]:
        ax.set_xlabel("time [s]")
    return fig, flat[: n + extra]


def _shade_pushes(ax: plt.Axes, result: EpisodeResult) -> None:
    for i, push in enumerate(result.config.pushes):
        ax.axvspan(push.onset_s, push.end_s, color="tab:red", alpha=0.12, label="push" if i == 0 else None)


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


_EE_ROWS = ((0, "position", "m"), (3, "velocity", "m/s"), (6, "acceleration", "m/s$^2$"))
_JOINT_ROWS = (("position", "rad"), ("velocity", "rad/s"), ("acceleration", "rad/s$^2$"))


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

    # Figure 1: the desired motion: the end-effector path (paper Fig. 1), or the joints' excitation.
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    if hasattr(result.config.path, "sample"):
        path_rows = sample_path(result.config.path, result.t)[s]
        rows = [(path_rows[:, lo : lo + 3], label, unit) for lo, label, unit in _EE_ROWS]
        labels, title, name = _AXES, "Desired end-effector motion (paper Fig. 1)", "fig01_desired_ee.png"
    else:
        rows = [
            (a[s], label, unit)
            for a, (label, unit) in zip((result.q_des, result.qd_des, result.qdd_des), _JOINT_ROWS, strict=True)
        ]
        labels = [f"q{j + 1}" for j in range(result.q_des.shape[1])]
        title, name = "Desired joint motion (Fourier excitation)", "fig01_desired_joints.png"
    for ax, (values, label, unit) in zip(axes, rows, strict=True):
        for k in range(values.shape[1]):
            ax.plot(t, values[:, k], label=labels[k])
        ax.set_ylabel(f"{label} [{unit}]")
        ax.legend(loc="upper right", ncol=min(len(labels), 7), fontsize="small")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{title}{suffix}")
    axes[-1].set_xlabel("time [s]")
    written.append(_save(fig, out_dir / name))

    n_joints = _n_joints(result)
    compact = n_joints <= COMPACT_JOINTS
    # Figure 2: the external force and the torque it causes.
    if collision:
        fig, axes = plt.subplots(2, 1, figsize=(8, 5.5 if compact else 6.5), sharex=True)
        for k in range(3):
            axes[0].plot(t, result.force[s, k], label=f"$F_{_AXES[k]}$")
        for k in range(n_joints):
            axes[1].plot(t, result.tau_ext[s, k], color=_joint_color(k, n_joints), label=f"joint {k + 1}")
        axes[0].set_ylabel("force [N]")
        axes[1].set_ylabel(r"$\tau_{ext} = J_c^T F$ [N m]" if not compact else r"$\tau_{ext} = J^T F$ [N m]")
        axes[0].legend(loc="upper right", ncol=3)
        axes[1].legend(loc="upper right", ncol=3 if compact else 4, fontsize=None if compact else 8)
        for ax in axes:
            ax.grid(alpha=0.3)
        points = sorted({p.point for p in result.config.pushes})
        where = "the end-effector" if points == [EE] else ", ".join(points)
        axes[0].set_title(f"External force at {where} and joint torque (paper Fig. 2){suffix}")
        axes[-1].set_xlabel("time [s]")
        written.append(_save(fig, out_dir / "fig02_external_force.png"))

    # Figures 4/8: joint and end-effector positions.
    n = num(4, 8)
    if compact:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
        joint_axes, ee_ax = [axes[0]] * n_joints, axes[1]
        axes[0].set_ylabel("joint position [rad]")
        axes[0].set_title(f"(a) joints (paper Fig. {n}a)")
    else:
        fig, panels = _joint_grid(n_joints, extra=1)
        joint_axes, ee_ax = panels[:n_joints], panels[-1]
        for k, ax in enumerate(joint_axes):
            ax.set_ylabel(f"q{k + 1} [rad]")
        joint_axes[0].set_title(f"(a) joints (paper Fig. {n}a)")
    for k in range(n_joints):
        color = _joint_color(k, n_joints)
        joint_axes[k].plot(t, result.q[s, k], color=color, label=f"q{k + 1}")
        joint_axes[k].plot(t, result.q_des[s, k], color=color, ls="--", lw=1, label=f"q{k + 1} desired")
    for k in range(3):
        color = _joint_color(k, 3)
        ee_ax.plot(t, result.ee[s, k], color=color, label=_AXES[k])
        ee_ax.plot(t, result.ee_des[s, k], color=color, ls="--", lw=1, label=f"{_AXES[k]} desired")
    ee_ax.set_ylabel("end-effector position [m]")
    ee_ax.set_title(f"(b) end-effector (paper Fig. {n}b)")
    for ax in dict.fromkeys([*joint_axes, ee_ax]):  # each panel once
        _shade_pushes(ax, result)
        if compact:
            ax.set_xlabel("time [s]")
        if compact or ax is joint_axes[0] or ax is ee_ax:  # a panel per joint: its y label names it
            ax.legend(fontsize=7, ncol=2, loc="upper right")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Actual (solid) and desired (dashed) positions{suffix}")
    written.append(_save(fig, out_dir / f"fig{n:02d}_positions.png"))

    # Figures 5/9: joint velocities and accelerations.
    qdd = result.qdd
    n = num(5, 9)
    if compact:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
        vel_axes, acc_axes = [axes[0]] * n_joints, [axes[1]] * n_joints
    else:
        # One row per joint: velocity on the left, acceleration on the right.
        fig, grid = plt.subplots(n_joints, 2, figsize=(12, 1.7 * n_joints + 0.8), sharex=True, squeeze=False)
        vel_axes, acc_axes = list(grid[:, 0]), list(grid[:, 1])
        for k in range(n_joints):
            vel_axes[k].set_ylabel(f"joint {k + 1}")
    for k in range(n_joints):
        color = _joint_color(k, n_joints)
        vel_axes[k].plot(t, result.qd[s, k], color=color, label=f"joint {k + 1}")
        vel_axes[k].plot(t, result.qd_des[s, k], color=color, ls="--", lw=1)
        acc_axes[k].plot(t, qdd[s, k], color=color, label=f"joint {k + 1}")
        acc_axes[k].plot(t, result.qdd_des[s, k], color=color, ls="--", lw=1)
    if compact:
        vel_axes[0].set_ylabel("joint velocity [rad/s]")
        acc_axes[0].set_ylabel("joint acceleration [rad/s$^2$]")
    units = ("", "") if compact else (" [rad/s]", " [rad/s$^2$]")  # a panel per joint: no y label to say it
    vel_axes[0].set_title(f"(a) velocities{units[0]} (paper Fig. {n}a)")
    acc_axes[0].set_title(f"(b) accelerations{units[1]} (paper Fig. {n}b)")
    for ax in dict.fromkeys([*vel_axes, *acc_axes]):
        _shade_pushes(ax, result)
        if compact:
            ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
    for ax in (vel_axes[-1], acc_axes[-1]):
        ax.set_xlabel("time [s]")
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


def _shade_unarmed(ax: plt.Axes, trace: DetectorTrace) -> None:
    """Hatch the time before the detector is armed (its alarms do not count then); all of it if never."""
    t_armed = trace.metrics.armed_at_s
    if not len(trace.t) or t_armed == 0.0:
        return
    end = float(trace.t[-1]) if t_armed is None else float(trace.t[0]) + t_armed
    ax.axvspan(float(trace.t[0]), end, facecolor="none", edgecolor="0.6", hatch="//", lw=0, label="not armed")


def residuals_figure(result: EpisodeResult, path: str | Path, caption: str, marks: tuple[float, ...] = ()) -> Path:
    """Each detector's residuals (solid) with thresholds (dashed), the true tau_ext (dotted), push windows
    shaded, collision events and the times in ``marks`` (changes of the arm) as vertical lines.

    Up to :data:`COMPACT_JOINTS` joints: one panel per detector (the paper's Figures 7 and 11); more: a grid
    with a row per joint and a column per detector."""
    s = slice(None, None, _EVERY)
    t = result.t[s]
    collision = bool(result.config.pushes)
    names = list(result.detectors)
    n_joints = _n_joints(result)
    compact = n_joints <= COMPACT_JOINTS
    if compact:
        fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.6 * max(1, len(names))), sharex=True, squeeze=False)
        panels = {(name, k): axes[i, 0] for i, name in enumerate(names) for k in range(n_joints)}
    else:
        cols = max(1, len(names))
        fig, axes = plt.subplots(
            n_joints, cols, figsize=(4.6 * cols + 1.0, 1.6 * n_joints + 1.0), sharex=True, squeeze=False
        )
        panels = {(name, k): axes[k, i] for i, name in enumerate(names) for k in range(n_joints)}
    for name in names:
        trace = result.detectors[name]
        ds = slice(None, None, max(1, len(trace.t) // 4000))
        thresholds = np.broadcast_to(np.asarray(trace.metrics.thresholds, dtype=float), (n_joints,))
        for k in range(n_joints):
            ax, color = panels[name, k], _joint_color(k, n_joints)
            ax.plot(trace.t[ds], trace.residual[ds, k], color=color, label=f"r{k + 1}")
            if collision:
                ax.plot(t, result.tau_ext[s, k], color=color, ls=":", lw=1)
            if trace.threshold_series is not None:  # thresholds that follow the state
                ax.plot(trace.t[ds], trace.threshold_series[ds, k], color=color, ls="--", lw=0.8)
                ax.plot(trace.t[ds], -trace.threshold_series[ds, k], color=color, ls="--", lw=0.8)
            else:
                ax.axhline(thresholds[k], color=color, ls="--", lw=0.8)
                ax.axhline(-thresholds[k], color=color, ls="--", lw=0.8)
        for ax in dict.fromkeys(panels[name, k] for k in range(n_joints)):
            _shade_pushes(ax, result)
            for event in trace.metrics.events:
                ax.axvline(event.onset_s, color="k", lw=0.6, alpha=0.5)
            for mark in marks:
                ax.axvline(mark, color="tab:purple", lw=1.5, ls="-.", label="change" if mark == marks[0] else None)
            if trace.diverged_at_s is not None:
                ax.axvline(trace.diverged_at_s, color="tab:red", lw=1.5, label="diverged")
            _shade_unarmed(ax, trace)
            ax.grid(alpha=0.3)
        if compact:
            ax = panels[name, 0]
            ax.set_ylabel(f"{name}\nr [N m]")
            ax.legend(fontsize=8, ncol=5, loc="upper right")
        else:
            panels[name, 0].set_title(name, fontsize=10)
            if name == names[0]:
                for k in range(n_joints):
                    panels[name, k].set_ylabel(f"joint {k + 1}\nr [N m]")
    title = f"Residuals (solid), thresholds (dashed), true tau_ext (dotted) ({caption})"
    if compact:
        axes[0, 0].set_title(title, fontsize=10)
    else:
        fig.suptitle(title, fontsize=10)
    for ax in axes[-1, :]:
        ax.set_xlabel("time [s]")
    return _save(fig, Path(path))
