"""The reproduction report: every quantitative claim of the paper beside what this testbed measures.

Run from the repository root:  ``.venv/bin/python experiments/reproduction.py``

It runs the built-in scenarios ``paper-contact-free``, ``paper-collision`` (the paper's detector at the
paper's gains), ``recommended`` (its gains raised as far as they stay stable, and this project's
adaptive residual) and ``paper-code`` (what the paper's published code did), and prints a Markdown table.
docs/reproduction.md quotes this output; ``tests/test_docs.py`` compares the two number by number, with
physical tolerances. Numbers at round-off level (below ``ROUND_OFF``, e.g. a residual with an exact model)
are printed as ``< 1e-12``: their digits depend on the CPU and the libraries, not on the physics.
"""

from __future__ import annotations

import re

import numpy as np

from detector.episode.run import EpisodeResult, run_episode
from detector.evaluation.metrics import push_windows
from detector.io.scenario import builtin_scenarios

ROUND_OFF = 1e-12
"""Below this a residual [N m] or a parameter change is round-off: printed as a bound, not as digits."""

COLUMNS = (
    ("paper-collision", "paper", "paper's law, paper's gains"),
    ("recommended", "paper", "paper's law, gains k=20, λ1=150, λ2=110"),
    ("recommended", "adaptive", "adaptive (this project)"),
    ("paper-code", "paper", "paper's law as in its code"),
)


def _small(value: float) -> str:
    """``value`` with two significant digits, or ``< 1e-12`` when it is round-off."""
    return f"< {ROUND_OFF:.0e}" if abs(value) < ROUND_OFF else f"{value:.2g}"


def _run(name: str) -> EpisodeResult:
    scenario = builtin_scenarios()[name]
    return run_episode(scenario.episode, scenario.detectors)


def _joints(push) -> str:
    return ",".join(map(str, push.joints)) or "none"


def _peaks(push, joints: tuple[int, ...]) -> str:
    return ", ".join(f"{push.peak_residual[j - 1]:+.2f}" for j in joints)


def _x_motion(result: EpisodeResult, name: str) -> tuple[float, list[str]]:
    """Largest drift of X_hat in contact-free time, and the parameters that move most across the pushes."""
    trace = result.detectors[name]
    x = trace.parameters
    pushes = result.config.pushes
    if not pushes:
        return float(np.abs(x - x[0]).max()), []
    jumps = np.zeros(x.shape[1])
    for push in pushes:
        i0 = np.searchsorted(trace.t, push.onset_s)
        i1 = np.searchsorted(trace.t, push.end_s + result.config.settle_s)
        jumps = np.maximum(jumps, np.abs(x[i0:i1] - x[i0]).max(axis=0))
    order = np.argsort(jumps)[::-1][:2]
    free = ~push_windows(trace.t, pushes, result.config.settle_s)
    return float(np.abs(x[free] - x[0]).max()), [f"x{k + 1} {trace.base_names[k]} ({jumps[k]:.2f})" for k in order]


def _diverged(result: EpisodeResult, det: str) -> str | None:
    t = result.detectors[det].diverged_at_s
    if t is None:
        return None
    what = re.search(r"X_hat\[\d+\] \(\w+\)", result.detectors[det].divergence or "")
    return f"diverged at {t:.1f} s ({what.group(0) if what else 'see summary.json'})"


def report() -> str:
    runs = {name: _run(name) for name in ("paper-contact-free", "paper-collision", "recommended", "paper-code")}
    free = runs["paper-contact-free"]
    coll = runs["paper-collision"]
    tau_ext = [coll.tau_ext[np.searchsorted(coll.t, p.onset_s + 0.05)] for p in coll.config.pushes]
    code = runs["paper-code"]
    tau_code = [code.tau_ext[np.searchsorted(code.t, p.onset_s + 0.05)] for p in code.config.pushes]
    head = "| claim (paper) | paper says | " + " | ".join(label for _, _, label in COLUMNS) + " | measured reason |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 3)]

    def row(claim: str, says: str, cells: list[str], reason: str) -> None:
        lines.append(f"| {claim} | {says} | " + " | ".join(cells) + f" | {reason} |")

    # Contact-free envelope (section 5.1, Figure 7).
    cf_paper = free.detectors["paper"].metrics.contact_free_max_abs_residual
    cf_adaptive = free.detectors["adaptive"].metrics.contact_free_max_abs_residual
    cells = []
    for scenario, det, _ in COLUMNS:
        if scenario == "paper-collision":
            cells.append(f"max abs r {_small(max(cf_paper))} N m")
        elif det == "adaptive":
            cells.append(f"max abs r {_small(max(cf_adaptive))} N m")
        else:
            m = runs[scenario].detectors[det].metrics.contact_free_max_abs_residual
            cells.append(_diverged(runs[scenario], det) or f"max abs r {_small(max(m))} N m (outside push windows)")
    row("contact-free residual", "inside ±2 (Fig. 7)", cells, "exact model: every residual is near 0 without contact")

    # X_hat without contact (Figure 6).
    drift, _ = _x_motion(free, "paper")
    drift_ad, _ = _x_motion(free, "adaptive")
    cells = [f"max abs ΔX̂ {_small(drift)}", "-", f"max abs ΔX̂ {_small(drift_ad)}", "-"]
    row("X̂ without contact", "stable evolution (Fig. 6)", cells, "exact model, so no gradient: X̂ stays at X")

    # The pushes (section 5.2, Figure 11).
    claims = (("only joint 3 crosses, peak −4.61", (3,)), ("joints 2 and 3, peaks 5.15 and 4.9", (2, 3)))
    for k, (says, joints) in enumerate(claims):
        cells = []
        for scenario, det, _ in COLUMNS:
            p = runs[scenario].detectors[det].metrics.pushes[k]
            delay = "missed" if not p.detected else f"{p.delay_ms:.0f} ms"
            text = f"joints {_joints(p)}; {delay}; peaks j{'/j'.join(map(str, joints))} {_peaks(p, joints)}"
            cells.append(_diverged(runs[scenario], det) or text)
        t = tau_ext[k]
        reason = (
            f"true τ_ext = J^T F = ({t[0]:+.1f}, {t[1]:+.1f}, {t[2]:+.1f}) N m"
            + (" (paper-code pushes: ({:+.1f}, {:+.1f}, {:+.1f}))".format(*tau_code[k]))
            + (
                ": joint 1 carries the largest torque, so a residual that estimates τ_ext crosses there first"
                if k == 0
                else "; at k = 0.2 the residual's 5 s time constant reaches only 1 - e^(-0.07) = 7 % in a 0.35 s push"
            )
        )
        row(f"push {k + 1}: {'[−25, 5, 0] N at 4 s, 1 s' if k == 0 else '[0, −15, 5] N at 33 s, 0.35 s'}", says,
            cells, reason)  # fmt: skip

    # X_hat during collisions (Figure 10).
    cells = []
    for scenario, det, _ in COLUMNS:
        _, movers = _x_motion(runs[scenario], det)
        cells.append(_diverged(runs[scenario], det) or "largest jumps: " + "; ".join(movers))
    row("X̂ at the collisions", "x4 and x6 jump (Fig. 10)", cells,
        "the paper's law adapts during contact and learns part of the push; the adaptive one is gated")  # fmt: skip

    # After the first push.
    cells = []
    for scenario, det, _ in COLUMNS:
        m = runs[scenario].detectors[det].metrics
        trace = runs[scenario].detectors[det]
        first = runs[scenario].config.pushes[0]
        late = (trace.t >= first.end_s + runs[scenario].config.settle_s) & (
            trace.t < runs[scenario].config.pushes[1].onset_s
        )
        text = f"max abs r {np.abs(trace.residual[late]).max():.2g} N m; {m.false_alarms.count} false alarms"
        cells.append(_diverged(runs[scenario], det) or text)
    row(
        "after push 1",
        "settles back without crossing",
        cells,
        "the slow residual decays with its 5 s time constant at k = 0.2",
    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(report())
