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
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files, never to a screen

import matplotlib.pyplot as plt
import numpy as np

from detector.control.trajectory import sample_path
from detector.episode.run import DetectorTrace, EpisodeResult
from detector.evaluation.residual import is_per_joint, residual_unit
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


class _Page(NamedTuple):
    """What every figure of one episode shares."""

    result: EpisodeResult
    out_dir: Path
    s: slice  # the plotted samples of the physics log
    t: np.ndarray  # their times [s]
    suffix: str  # `` - title`` or empty
    collision: bool  # the episode has pushes: the collision figures' numbers
    n_joints: int
    compact: bool  # all joints in one panel (the paper's layout)

    def number(self, contact_free: int, hit: int) -> int:
        """The paper's figure number of a contact-free or a collision episode."""
        return hit if self.collision else contact_free


def write_figures(result: EpisodeResult, out_dir: str | Path, title: str = "") -> list[Path]:
    """Write the figures of ``result`` as PNGs into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = slice(None, None, _EVERY)
    n_joints = _n_joints(result)
    page = _Page(
        result=result,
        out_dir=out_dir,
        s=s,
        t=result.t[s],
        suffix=f" - {title}" if title else "",
        collision=bool(result.config.pushes),
        n_joints=n_joints,
        compact=n_joints <= COMPACT_JOINTS,
    )
    written = [_desired_figure(page)]
    if page.collision:
        written.append(_force_figure(page))
    written.append(_positions_figure(page))
    written.append(_velocities_figure(page))
    written.extend(_parameters_figures(page))
    # Figures 7/11: residuals with thresholds, push windows shaded, the true torque for reference.
    n = page.number(7, 11)
    written.append(residuals_figure(result, out_dir / f"fig{n:02d}_residuals.png", f"paper Fig. {n}{page.suffix}"))
    return written


def _desired_figure(page: _Page) -> Path:
    """Figure 1: the desired motion: the end-effector path (paper Fig. 1), or the joints' excitation."""
    result, s, t = page.result, page.s, page.t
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
    axes[0].set_title(f"{title}{page.suffix}")
    axes[-1].set_xlabel("time [s]")
    return _save(fig, page.out_dir / name)


def _force_figure(page: _Page) -> Path:
    """Figure 2: the external force and the torque it causes."""
    result, s, t, n_joints, compact = page.result, page.s, page.t, page.n_joints, page.compact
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
    axes[0].set_title(f"External force at {where} and joint torque (paper Fig. 2){page.suffix}")
    axes[-1].set_xlabel("time [s]")
    return _save(fig, page.out_dir / "fig02_external_force.png")


def _positions_figure(page: _Page) -> Path:
    """Figures 4/8: joint and end-effector positions, actual (solid) and desired (dashed)."""
    result, s, t, n_joints, compact = page.result, page.s, page.t, page.n_joints, page.compact
    n = page.number(4, 8)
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
    fig.suptitle(f"Actual (solid) and desired (dashed) positions{page.suffix}")
    return _save(fig, page.out_dir / f"fig{n:02d}_positions.png")


def _velocities_figure(page: _Page) -> Path:
    """Figures 5/9: joint velocities and accelerations, actual (solid) and desired (dashed)."""
    result, s, t, n_joints, compact = page.result, page.s, page.t, page.n_joints, page.compact
    qdd = result.qdd
    n = page.number(5, 9)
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
    fig.suptitle(f"Actual (solid) and desired (dashed){page.suffix}")
    return _save(fig, page.out_dir / f"fig{n:02d}_velocities_accelerations.png")


def _parameters_figures(page: _Page) -> list[Path]:
    """Figures 6/10: the adapted parameters of each adaptive detector, a panel per link."""
    result = page.result
    n = page.number(6, 10)
    written = []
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
        axes[0, 0].set_title(f"Adapted base parameters, detector '{name}' (paper Fig. {n}){page.suffix}")
        written.append(_save(fig, page.out_dir / f"fig{n:02d}_parameters_{name}.png"))
    return written


def _shade_unarmed(ax: plt.Axes, trace: DetectorTrace) -> None:
    """Hatch the time before the detector is armed (its alarms do not count then); all of it if never."""
    t_armed = trace.metrics.armed_at_s
    if not len(trace.t) or t_armed == 0.0:
        return
    end = float(trace.t[-1]) if t_armed is None else float(trace.t[0]) + t_armed
    ax.axvspan(float(trace.t[0]), end, facecolor="none", edgecolor="0.6", hatch="//", lw=0, label="not armed")


def _residual_panels(
    names: list[str], widths: dict[str, int], n_joints: int, compact: bool
) -> tuple[plt.Figure, np.ndarray, dict[tuple[str, int], plt.Axes]]:
    """The figure, its axes and the panel of each (detector, residual entry): one panel per detector up to
    :data:`COMPACT_JOINTS` joints; else a row per joint and a column per detector, where a residual of one
    number (width 1) takes the column's first panel and the others are hidden."""
    if compact:
        fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.6 * max(1, len(names))), sharex=True, squeeze=False)
        return fig, axes, {(name, k): axes[i, 0] for i, name in enumerate(names) for k in range(widths[name])}
    cols = max(1, len(names))
    fig, axes = plt.subplots(
        n_joints, cols, figsize=(4.6 * cols + 1.0, 1.6 * n_joints + 1.0), sharex=True, squeeze=False
    )
    panels = {(name, k): axes[k, i] for i, name in enumerate(names) for k in range(widths[name])}
    for i, name in enumerate(names):
        if widths[name] == 1 and n_joints > 1:
            for ax in axes[1:, i]:
                ax.set_visible(False)
            axes[0, i].tick_params(labelbottom=True)
            axes[0, i].set_xlabel("time [s]")
    return fig, axes, panels


def _draw_residual(ax: plt.Axes, result: EpisodeResult, trace: DetectorTrace, k: int, per_joint: bool) -> None:
    """Entry k of a detector's residual (solid) and its thresholds (dashed); for a residual per joint the
    true tau_ext,k (dotted) too, which a residual of one number does not estimate."""
    s = slice(None, None, _EVERY)
    n_joints = _n_joints(result)
    ds = slice(None, None, max(1, len(trace.t) // 4000))
    width = trace.residual.shape[1]
    thresholds = np.broadcast_to(np.asarray(trace.metrics.thresholds, dtype=float), (width,))
    color = _joint_color(k, n_joints)
    label = f"r{k + 1}" if per_joint else f"r [{residual_unit(trace)}]"
    ax.plot(trace.t[ds], trace.residual[ds, k], color=color, label=label)
    if result.config.pushes and per_joint:
        ax.plot(result.t[s], result.tau_ext[s, k], color=color, ls=":", lw=1)
    if trace.threshold_series is not None:  # thresholds that follow the state
        ax.plot(trace.t[ds], trace.threshold_series[ds, k], color=color, ls="--", lw=0.8)
        ax.plot(trace.t[ds], -trace.threshold_series[ds, k], color=color, ls="--", lw=0.8)
    else:
        ax.axhline(thresholds[k], color=color, ls="--", lw=0.8)
        ax.axhline(-thresholds[k], color=color, ls="--", lw=0.8)


def _mark_times(ax: plt.Axes, result: EpisodeResult, trace: DetectorTrace, marks: tuple[float, ...]) -> None:
    """Push windows shaded, collision events, changes of the arm and a divergence as vertical lines, the
    time before arming hatched."""
    _shade_pushes(ax, result)
    for event in trace.metrics.events:
        ax.axvline(event.onset_s, color="k", lw=0.6, alpha=0.5)
    for mark in marks:
        ax.axvline(mark, color="tab:purple", lw=1.5, ls="-.", label="change" if mark == marks[0] else None)
    if trace.diverged_at_s is not None:
        ax.axvline(trace.diverged_at_s, color="tab:red", lw=1.5, label="diverged")
    _shade_unarmed(ax, trace)
    ax.grid(alpha=0.3)


def residuals_figure(result: EpisodeResult, path: str | Path, caption: str, marks: tuple[float, ...] = ()) -> Path:
    """Each detector's residuals (solid) with thresholds (dashed), the true tau_ext (dotted), push windows
    shaded, collision events and the times in ``marks`` (changes of the arm) as vertical lines.

    Up to :data:`COMPACT_JOINTS` joints: one panel per detector (the paper's Figures 7 and 11); more: a grid
    with a row per joint and a column per detector. A residual of one number
    (:mod:`detector.evaluation.residual`) is one curve, ``r`` in its unit, in one panel.

    Raises:
        InvalidParameterError: a residual neither n nor 1 wide, naming the detector.
    """
    names = list(result.detectors)
    n_joints = _n_joints(result)
    compact = n_joints <= COMPACT_JOINTS
    per_joint = {
        name: is_per_joint(name, tr.residual.shape[1], n_joints, residual_unit(tr))
        for name, tr in result.detectors.items()
    }
    widths = {name: n_joints if per_joint[name] else 1 for name in names}
    fig, axes, panels = _residual_panels(names, widths, n_joints, compact)
    first_per_joint = next((name for name in names if per_joint[name]), None)
    for name in names:
        trace = result.detectors[name]
        for k in range(widths[name]):
            _draw_residual(panels[name, k], result, trace, k, per_joint[name])
        for ax in dict.fromkeys(panels[name, k] for k in range(widths[name])):
            _mark_times(ax, result, trace, marks)
        unit = residual_unit(trace)
        if compact:
            ax = panels[name, 0]
            ax.set_ylabel(f"{name}\nr [{unit}]")
            ax.legend(fontsize=8, ncol=5, loc="upper right")
        else:
            panels[name, 0].set_title(name, fontsize=10)
            if not per_joint[name]:
                panels[name, 0].set_ylabel(f"r [{unit}]")
            elif name == first_per_joint:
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
