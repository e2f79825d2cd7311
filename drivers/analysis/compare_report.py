"""PNG figures of a comparison: planned vs commanded vs actual joints, setpoint errors, periods.

The only module of :mod:`drivers` that imports matplotlib (Agg backend, imported inside
:func:`write_report`), so nothing else pays for it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from drivers.analysis.compare import split_stop_ramp
from drivers.analysis.pairing import extra_distances_rad, pair_commands, recorded_sample_indices


def write_report(out_dir: str | Path, planned_t_s: Any, planned_q: Any, run: dict[str, Any],
                 title: str) -> list[Path]:  # fmt: skip
    """Write ``joints.png`` and ``errors.png`` (error and period) into ``out_dir``; return paths.

    ``run`` is :func:`drivers.analysis.compare.load_run`'s result; times are shown from the
    first command.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    planned_t_s, planned_q = np.asarray(planned_t_s, float), np.asarray(planned_q, float)
    cns = np.array([c.arrival_ns for c in run["commands"]], dtype=np.int64)
    order = np.argsort(cns, kind="stable")
    commands = [run["commands"][j] for j in order]
    cns = cns[order]
    cq = np.array([c.q_rad for c in commands], dtype=float).reshape(-1, 6)
    t0 = int(cns[0]) if cns.size else 0
    paths = []

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for j, ax in enumerate(axes.flat):
        ax.plot(planned_t_s, planned_q[:, j], label="planned", lw=2.5, alpha=0.5)
        if cns.size:
            ax.plot((cns - t0) / 1e9, cq[:, j], label="commanded", lw=1.0)
        if run.get("actual") is not None:
            a_ns, a_q = run["actual"]
            sel = (a_ns >= t0) & (a_ns <= (cns[-1] if cns.size else a_ns[-1]))
            ax.plot((a_ns[sel] - t0) / 1e9, a_q[sel, j], "--", label="actual", lw=1.0)
        ax.set_ylabel(f"q{j + 1} (rad)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(f"{title}: joints")
    fig.tight_layout()
    paths.append(out / "joints.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, (ax_e, ax_p) = plt.subplots(2, 1, figsize=(10, 6))
    paired, ramp = split_stop_ramp(commands)  # a declared stop ramp is no plan sample
    if paired:
        pns = np.array([c.arrival_ns for c in paired], dtype=np.int64)
        pq = np.array([c.q_rad for c in paired], dtype=float).reshape(-1, 6)
        pairing = pair_commands(planned_q, pq, recorded_sample_indices([c.extra for c in paired]))
        idx, ok = pairing.sample_of_command, pairing.matched
        err = np.max(np.abs(pq[ok] - planned_q[idx[ok]]), axis=1)
        ax_e.semilogy(planned_t_s[idx[ok]], np.maximum(err, 1e-18), ".", ms=2, label="matched")
        if not np.all(ok):
            far = extra_distances_rad(planned_q, pq, pairing)
            ax_e.semilogy((pns[~ok] - t0) / 1e9, np.maximum(far, 1e-18), "rx", ms=5,
                          label="extra (distance from the plan)")  # fmt: skip
        missing = pairing.missing_samples
        if missing.size:
            ax_e.vlines(planned_t_s[missing], 0, 1, transform=ax_e.get_xaxis_transform(),
                        color="tab:orange", alpha=0.3, lw=0.8,
                        label=f"missing ({missing.size})")  # fmt: skip
        if ramp:
            ax_e.axvspan(
                (ramp[0].arrival_ns - t0) / 1e9,
                (ramp[-1].arrival_ns - t0) / 1e9,
                color="tab:red",
                alpha=0.15,
                label=f"stop ramp ({len(ramp)})",
            )
        ax_e.legend(loc="best", fontsize=8)
    if cq.shape[0]:
        gaps_ms = np.diff(cns) / 1e6
        ax_p.plot((cns[1:] - t0) / 1e9, gaps_ms, ".", ms=2)
    # short axis labels, the long descriptions as titles: a label longer than its axis is cut
    ax_e.set_title("setpoint error: max over joints of |commanded - planned|", fontsize=10)
    ax_e.set_ylabel("error (rad)")
    ax_e.grid(alpha=0.3)
    ax_p.set_title("command inter-arrival times", fontsize=10)
    ax_p.set_ylabel("period (ms)")
    ax_p.set_xlabel("t (s)")
    ax_p.grid(alpha=0.3)
    fig.suptitle(f"{title}: setpoint error and period")
    fig.tight_layout()
    paths.append(out / "errors.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths
