"""`flycore figures`: the paper's Figures 10–13 from the presets, plus the steady body
angle against the forward-speed set-point (flies in wind tunnels, paper §II.E.3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flycore.analysis import settled_mean, wingbeat_average
from flycore.scenario import load
from flycore.simulation import Simulation

# m/s, forward-speed set-points of the sweep: to 1.0 m/s on `forward_step`'s gain schedule
# (docs/control.md, "The flight envelope").
SPEEDS = (0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0)


def _run(name: str, overrides=(), progress=None):
    sim = Simulation(load(name, list(overrides)))
    sim.run()
    if progress:
        progress()
    return sim.recorder.as_dict(), sim.plant.f0


def _tracking(ax, r, f, signal, setpoint, label, ylabel, loc):
    """A signal (grey), its wingbeat average and its set-point, as in Figs. 10–12."""
    ax.plot(r["t"], r[signal], color="0.8", lw=0.6)
    ax.plot(r["t"], wingbeat_average(r["t"], r[signal], f), label=label)
    ax.plot(r["t"], r[setpoint], "r", label="set-point")
    ax.set(ylabel=ylabel)
    ax.legend(loc=loc)


def _overlay(ax, r, f, signal, loc, ncol=1):
    """The ideal-sensor preset's wingbeat average, dashed, beside a paper-chain curve."""
    ax.plot(r["t"], wingbeat_average(r["t"], r[signal], f), "--", color="0.4", lw=0.8,
            label="ideal sensors")
    ax.legend(loc=loc, ncol=ncol, fontsize="small")


def _axes(plt, rows: int, title: str):
    fig, axes = plt.subplots(rows, 1, figsize=(7, 2.6 * rows), sharex=True, squeeze=False)
    fig.suptitle(title)
    return fig, axes[:, 0]


def forward_speed_sweep(speeds=SPEEDS, progress=None) -> list[tuple[float, float, float]]:
    """(set-point, settled forward speed, settled body angle) for each forward step."""
    out = []
    for v in speeds:
        r, _ = _run("forward_step", [f"controller.forward_velocity.setpoint.after={v}"],
                    progress)
        out.append((v, settled_mean(r["t"], r["vx"], 0.5),
                    settled_mean(r["t"], r["pitch"], 0.5)))
    return out


def make_figures(out: str | Path, progress=None) -> list[Path]:
    """Write the PNGs into `out`; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig, name):
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)

    r, f = _run("pitch_rate_sine_paper", progress=progress)
    ideal, _ = _run("pitch_rate_sine", progress=progress)
    fig, (ax,) = _axes(plt, 1, "Fig. 10 — tracking a sinusoidal pitch-rate command "
                       "(halteres + G(s))")
    _tracking(ax, r, f, "pitch_rate", "setpoint_pitch_rate",
              "pitch rate (wingbeat average), halteres + G(s)", "pitch rate (rad/s)",
              "upper right")
    _overlay(ax, ideal, f, "pitch_rate", "lower center", ncol=3)
    ax.set(xlabel="time (s)")
    save(fig, "fig10_pitch_rate.png")

    r, f = _run("forward_step_paper", progress=progress)
    ideal, _ = _run("forward_step", progress=progress)
    fig, (a, b) = _axes(plt, 2, "Fig. 11 — forward-velocity step (halteres + G(s))")
    _tracking(a, r, f, "vx", "setpoint_forward_velocity",
              "forward velocity, halteres + G(s)", "velocity (m/s)", "lower right")
    _overlay(a, ideal, f, "vx", "lower right")
    b.plot(r["t"], np.degrees(r["pitch"]), label="halteres + G(s)")
    b.plot(ideal["t"], np.degrees(ideal["pitch"]), "--", color="0.4", lw=0.8,
           label="ideal sensors")
    b.set(xlabel="time (s)", ylabel="body pitch angle (°)")
    b.legend(loc="upper right", fontsize="small")
    save(fig, "fig11_forward_step.png")

    r, f = _run("vertical_velocity_step_paper", progress=progress)
    ideal, _ = _run("vertical_velocity_step", progress=progress)
    fig, (ax,) = _axes(plt, 1, "Fig. 12 — vertical-velocity step (halteres + G(s))")
    _tracking(ax, r, f, "vz", "setpoint_vertical_velocity", "vertical velocity, halteres + G(s)",
              "velocity (m/s)", "lower right")
    _overlay(ax, ideal, f, "vz", "lower right")
    ax.set(xlabel="time (s)")
    save(fig, "fig12_vertical_step.png")

    r, f = _run("tunnel", progress=progress)
    fig, (a, b) = _axes(plt, 2, "Fig. 13 — visual estimates in the tunnel")
    a.plot(r["t"], np.degrees(r["stripe_angle"]), label="visual σ")
    a.plot(r["t"], -np.degrees(r["yaw"]), "r", label="actual σ")
    a.set(ylabel="σ (°)")
    a.legend(loc="upper right")
    b.plot(r["t"], 1e3 * r["estimate_lateral_position"], label="visual p")
    b.plot(r["t"], 1e3 * r["y"], "r", label="actual p")
    b.set(xlabel="time (s)", ylabel="lateral position (mm)")
    b.legend(loc="upper right")
    save(fig, "fig13_tunnel.png")

    paths.append(body_angle_figure(out, progress))
    paths.append(conventions_figure(out))
    return paths


def body_angle_figure(out: str | Path, progress=None) -> Path:
    """The steady body angle against the forward-speed set-point (`forward_step`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweep = np.array(forward_speed_sweep(progress=progress))
    fig, (ax,) = _axes(plt, 1, "Steady body angle against forward speed")
    ax.plot(sweep[:, 1], np.degrees(sweep[:, 2]), "o-", label="forward_step, settled")
    ax.set(xlabel="forward speed (m/s)", ylabel="steady body pitch angle (°)")
    ax.legend(loc="upper right", fontsize="small")
    fig.tight_layout()
    path = Path(out) / "body_angle_vs_speed.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def conventions_figure(out: str | Path, phase: float = 0.25) -> Path:
    """The fly's meshes in its body frame (FLU) at a wingbeat phase, with the axes and
    the named rotations of docs/conventions.md."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flycore.plant import Plant
    from flycore.scenario import Scenario

    plant = Plant(Scenario(initial={"body_angle_deg": 0.0, "wing_phase": phase}))
    model = plant.model
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    mm = 1e3
    body = model.body_mesh
    ax.plot_trisurf(*(body.vertices.T * mm), triangles=body.faces, color="0.75", alpha=0.6,
                    linewidth=0)
    for wing, rot in zip(model.wings, plant.desired_wing_rotations(), strict=True):
        v = wing.mesh.vertices @ rot.T + wing.hinge
        ax.plot_trisurf(*(v.T * mm), triangles=wing.mesh.faces, color="tab:blue", alpha=0.35,
                        linewidth=0)
    for axis, name, colour in ((0, "x: roll, to the head", "tab:red"),
                               (1, "y: pitch, to the left", "tab:green"),
                               (2, "z: yaw, dorsal", "tab:purple")):
        tip = np.zeros(3)
        tip[axis] = 2.0
        ax.quiver(0, 0, 0, *tip, color=colour, arrow_length_ratio=0.1, linewidth=2)
        ax.text(*(tip * 1.1), name, color=colour)
    ax.set(xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)",
           title="Body frame (FLU), origin at the body's COM\n"
                 "roll_rate = ω_x (right wing down), pitch_rate = −ω_y (nose up), "
                 "yaw_rate = ω_z (nose left)")
    ax.title.set_fontsize(9)
    ax.set_box_aspect((3, 6, 2.5))  # equal scales on the three axes
    ax.set_xlim(-1.5, 1.5)
    ax.set_ylim(-3, 3)
    ax.set_zlim(-1, 1.5)
    ax.view_init(elev=30, azim=-130)
    path = Path(out) / "fly_frames.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
