"""Unknown dynamics: when adaptation earns its keep and when it hurts, in numbers.

Run from the repository root:  ``.venv/bin/python experiments/unknown_dynamics.py [--figures DIR]
[--scenarios NAMES]``

Runs the built-in scenarios of model error (fixed +30 % and random +-30 %), payload change, friction
drift and sensor noise, each with and without the paper's pushes, and all of them at once, with four
detectors: the fixed momentum observer, the paper's law at its gains (``paper``) and at the gains
``experiments/paper_gains.py`` recommends (``paper-tuned``), and this project's acceleration-free
adaptive residual (``adaptive``). It prints the table docs/unknown-dynamics.md quotes, the noise
comparison at equal bandwidth and how much of X the paper's path can identify, and writes one residual
figure per scenario into ``--figures`` (default ``runs/unknown-dynamics``). ``--scenarios`` (a comma
list) runs only those scenarios in the scenario table and the ablation (for a quick look; the tables
then cover fewer rows).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from detector.control.trajectory import EllipsePath, JointTrajectory
from detector.detectors import AdaptiveConfig, MomentumConfig, PaperConfig
from detector.episode.run import DetectorSpec, EpisodeResult, run_episode
from detector.evaluation.metrics import recovery_time
from detector.io.figures import residuals_figure
from detector.io.scenario import builtin_scenarios
from detector.model.dynamics import AnalyticModel

SCENARIOS = [
    f"{base}{variant}"
    for base in ("model-error", "model-error-random", "payload", "friction-drift", "sensor-noise")
    for variant in ("", "-contact-free")
] + ["payload-announced", "all-at-once"]


def _change_time(result: EpisodeResult) -> float | None:
    """When the arm changed: the payload, or the start for a wrong model; None for a drift or noise."""
    changes = result.config.changes
    if changes.has_payload:
        return changes.payload_at_s
    if any(d.spec.arm != result.config.arm for d in result.detectors.values()):
        return 0.0
    return None


def _row(name: str, det: str, result: EpisodeResult) -> str:
    trace = result.detectors[det]
    m = trace.metrics
    fa = f"{m.false_alarms.count} ({m.false_alarms.total_time_s:.2f} s)"
    for loads, what in ((m.unexpected_loads, "unexpected load"), (m.announced_loads, "announced load")):
        if loads.count:
            fa += f" + {loads.count} {what} ({loads.total_time_s:.2f} s)"
    delays = (
        ", ".join(
            "-" if p.delay_ms is None else f"{p.delay_ms:.0f}" + ("*" if p.alarm_at_onset else "") for p in m.pushes
        )
        or "no push"
    )
    t_change = _change_time(result)
    recovery = "-"
    if t_change is not None:
        nexts = [p.onset_s for p in result.config.pushes if p.onset_s > t_change]
        end = min(nexts) if nexts else result.config.duration_s
        rec = recovery_time(trace.t, trace.residual, trace.spec.thresholds, t_change, end)
        recovery = "never" if rec is None else f"{rec:.2f} s"
    envelope = ", ".join(f"{v:.2f}" for v in m.contact_free_max_abs_residual)
    x_err = "-"
    if trace.parameters is not None and trace.diverged_at_s is None:
        err = np.abs(trace.parameters[-1] - result.true_parameters(det))
        k = int(np.argmax(err))
        x_err = f"{err[k]:.2f} ({trace.base_names[k]})"
    if trace.diverged_at_s is not None:
        fa, delays, recovery, envelope = f"diverged at {trace.diverged_at_s:.1f} s", "-", "-", "-"
    return f"| {name} | {det} | {fa} | {delays} | {recovery} | {envelope} | {x_err} |"


def scenario_table(figures: Path | None, names: list[str] = SCENARIOS) -> str:
    lines = [
        "| scenario | detector | false alarms (time in alarm) | push delays [ms] | back under T/2 after the change"
        " | contact-free max abs r [N m] | max abs (X̂ − X) at the end |",
        "|---|---|---|---|---|---|---|",
    ]
    scenarios = builtin_scenarios()
    for name in names:
        scenario = scenarios[name]
        result = run_episode(scenario.episode, scenario.detectors)
        for det in result.detectors:
            lines.append(_row(name, det, result))
        if figures is not None:
            figures.mkdir(parents=True, exist_ok=True)
            change = _change_time(result)
            marks = (change,) if change else ()
            residuals_figure(result, figures / f"{name}.png", name, marks)
    return "\n".join(lines)


def noise_comparison() -> str:
    """Equal bandwidth K = 20: the paper's residual (differenced acceleration, adaptation off) vs ours."""
    scenario = builtin_scenarios()["sensor-noise-contact-free"]
    frozen = PaperConfig(k=20.0, lambda1=1e12, lambda2=1e12)
    specs = [
        DetectorSpec("paper", frozen, name="eq. 3.8, q̈ by differences, X̂ frozen"),
        DetectorSpec("paper", PaperConfig(k=20.0, lambda1=150.0, lambda2=110.0), name="eq. 3.8 + 3.9 (paper-tuned)"),
        DetectorSpec("momentum", MomentumConfig(k=20.0), name="momentum"),
        DetectorSpec("adaptive", AdaptiveConfig(k=20.0), name="adaptive"),
    ]
    result = run_episode(scenario.episode, specs)
    rows = [
        "| residual at K = 20 /s, sensor noise, no contact | max abs r [N m] | RMS r [N m] | false alarms |",
        "|---|---|---|---|",
    ]
    rms = {}
    for name, trace in result.detectors.items():
        rms[name] = float(np.sqrt(np.mean(trace.residual**2)))
        peak = ", ".join(f"{v:.2f}" for v in trace.metrics.contact_free_max_abs_residual)
        rows.append(f"| {name} | {peak} | {rms[name]:.3f} | {trace.metrics.false_alarms.count} |")
    names = list(rms)
    rows.append(
        f"\nAt equal bandwidth differencing the velocity costs nothing by itself (RMS {rms[names[0]]:.3f} against "
        f"the momentum observer's {rms[names[2]]:.3f}: the Euler-integrated M(q) q̈ telescopes into a momentum "
        f"difference); the paper's adaptation on the noisy Y does: its RMS is {rms[names[1]] / rms[names[3]]:.1f} "
        f"times the acceleration-free adaptive residual's."
    )
    return "\n".join(rows)


def ablation(names: list[str] = SCENARIOS) -> str:
    """The adaptive residual's smoothing, dead zone and gate ratio over the scenarios: why the defaults are
    what they are."""
    variants = {
        "raw r, no dead zone, η 0.8": AdaptiveConfig(smoothing_s=0.0, noise_sigmas=0.0, rollback_s=0.0),
        "raw r, noise-aware dead zone, η 0.8 (the default before)": AdaptiveConfig(smoothing_s=0.0, rollback_s=0.0),
        "r over 5 ms, no dead zone, η 0.5": AdaptiveConfig(noise_sigmas=0.0, gate_ratio=0.5),
        "r over 5 ms, no dead zone, η 0.8": AdaptiveConfig(noise_sigmas=0.0),
        "r over 5 ms, noise-aware dead zone, η 0.5": AdaptiveConfig(gate_ratio=0.5),
        "r over 5 ms, noise-aware dead zone, η 0.8, no rollback": AdaptiveConfig(rollback_s=0.0),
        "r over 5 ms, noise-aware dead zone, η 0.8, rollback 10 ms (default)": AdaptiveConfig(),
    }
    totals = {name: [0, 0.0, 0] for name in variants}
    share = dict.fromkeys(variants, "-")  # of the samples that adapted, in all-at-once
    drift = dict.fromkeys(variants, "-")  # max |X_hat - X| at the end of sensor-noise
    scenarios = builtin_scenarios()
    for name in names:
        scenario = scenarios[name]
        arm = next(d.arm for d in scenario.detectors if d.kind == "adaptive")
        specs = [DetectorSpec("adaptive", cfg, arm=arm, name=v) for v, cfg in variants.items()]
        result = run_episode(scenario.episode, specs)
        for v, trace in result.detectors.items():
            m = trace.metrics
            totals[v][0] += m.false_alarms.count
            totals[v][1] += m.false_alarms.total_time_s
            totals[v][2] += sum(not p.detected or p.alarm_at_onset for p in m.pushes)
            if name == "all-at-once":
                share[v] = f"{100.0 * float(np.mean(trace.adapting)):.0f} %"
            if name == "sensor-noise" and trace.parameters is not None:
                drift[v] = f"{float(np.max(np.abs(trace.parameters[-1] - result.true_parameters(v)))):.2f}"
    rows = [
        f"| adaptive residual over the {len(names)} scenarios above | false alarms | time in alarm [s] "
        "| pushes missed or masked | samples adapted in all-at-once | max abs (X̂ − X) at the end of sensor-noise |",
        "|---|---|---|---|---|---|",
    ]
    rows += [f"| {v} | {fa} | {tt:.1f} | {miss} | {share[v]} | {drift[v]} |" for v, (fa, tt, miss) in totals.items()]
    return "\n".join(rows)


def excitation() -> str:
    """How many base-parameter directions the paper's path excites: singular values of the stacked Y."""
    model = AnalyticModel()
    traj = JointTrajectory(model, EllipsePath(), np.array(model.params.q_home))
    rows = [model.regressor(*traj(k * 0.01)) for k in range(2001)]
    sv = np.linalg.svd(np.vstack(rows), compute_uv=False)
    rel = sv / sv[0]
    strong = int(np.sum(rel > 1e-2))
    return (
        f"Excitation: stacking Y along the paper's path every 10 ms, {strong} of the {model.base.size} base-parameter "
        f"directions are above 1 % of the strongest and the weakest is at {rel[-1]:.1e} (singular values relative "
        f"to the largest: {', '.join(f'{v:.1e}' for v in rel)}): errors along the weak ones are learned slowly, "
        "and show when a push moves the arm off the path."
    )


def report(figures: Path | None = None, names: list[str] = SCENARIOS) -> str:
    """Every table of this experiment, as docs/unknown-dynamics.md quotes it (figures into ``figures`` if given)."""
    return "\n\n".join([scenario_table(figures, names), noise_comparison(), ablation(names), excitation()])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, default=Path("runs/unknown-dynamics"), help="figure directory")
    parser.add_argument(
        "--scenarios", metavar="NAMES", help=f"comma list of scenarios (default all: {', '.join(SCENARIOS)})"
    )
    args = parser.parse_args()
    names = SCENARIOS if args.scenarios is None else args.scenarios.split(",")
    unknown = sorted(set(names) - set(SCENARIOS))
    if unknown:
        parser.error(f"unknown scenario(s) {', '.join(unknown)}; choose from {', '.join(SCENARIOS)}")
    print(report(args.figures, names))


if __name__ == "__main__":
    main()
