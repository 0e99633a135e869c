"""The report's figures 1–18, drawn with matplotlib (Agg) from :mod:`figures.data`.

Each figure is a :class:`FigureSpec`: a number, a file name, a title with its parameters, the
function that computes its data and the drawing helper of its kind (one helper per kind:
signed-distance samples, world, potential fields, paths, control field, arm, sweep success map).
:func:`write_figures` computes and writes them with a progress bar; ``armplan figures`` calls it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Polygon
from numpy.typing import NDArray
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

import robots
from armplan.figures import data as fd
from planners.potentials import Attractive, Potential, Repulsive, Shape, Total
from planners.result import Status
from planners.world import World, load_world

T = TypeVar("T")
FloatArray = NDArray[np.float64]

DEFAULT_OUT = Path("docs/figures")
"""Where ``armplan figures`` writes by default (relative to the working directory)."""
VALUE_CLIP = 1000.0
"""Potential values above this are drawn at this value (log color scale)."""
GRADIENT_CLIP = 100.0
"""Gradient norms above this are drawn at this norm (log color scale)."""
VALUE_FLOOR = 1e-2
"""Lower end of the log color scale of potential values."""
CONTROL_CLIP = 10.0
"""Control norms above this are drawn at this norm [m/s]."""
LINK_COLORS = ("#1f59d9", "#f2731a")
"""Link 1 and link 2, the URDF's colors."""
START_COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e")
SET_STYLES: tuple[Literal["-", "--", ":"], ...] = ("-", "--", ":")
"""Line styles of the parameter sets of one path figure, in order."""


@dataclass(frozen=True)
class Resolution:
    """How finely the grids of the field figures are sampled.

    Attributes:
        grid: Points per axis of the potential fields (figures 3–5, 11–13).
        control_grid: Points per axis of the CLF-CBF control field (figure 16).
        arrows: Arrows per axis of the gradient panels.
        dpi: Resolution of the PNG files [dots per inch].
    """

    grid: int = 201
    control_grid: int = 21
    arrows: int = 25
    dpi: int = 110


FULL = Resolution()
"""The resolution of the committed figures."""


@dataclass(frozen=True)
class Inputs:
    """What every figure is computed from.

    Attributes:
        world: The sphere world.
        point: The point robot.
        arm: The two-link arm.
        resolution: Grid sizes.
    """

    world: World
    point: robots.Robot
    arm: robots.Robot
    resolution: Resolution = FULL

    @classmethod
    def load(cls, resolution: Resolution = FULL) -> Inputs:
        """The shipped sphere world and both robots."""
        return cls(
            load_world("sphereworld"), robots.load("point"), robots.load("two_link"), resolution
        )

    def grid(self, points: int | None = None) -> fd.Grid:
        """The field grid over the world (``resolution.grid`` points per axis by default)."""
        return fd.Grid.over(self.world, points or self.resolution.grid)

    def goal3(self, goal: int) -> FloatArray:
        """Goal ``goal`` as a 3-D point [m]."""
        return np.asarray(self.world.goals[goal], dtype=float)


@dataclass(frozen=True)
class FigureSpec(Generic[T]):
    """One figure of the report.

    Attributes:
        number: Figure number, 1–18.
        name: File name stem.
        title: Title, with the parameters.
        compute: Computes the figure's data.
        draw: Draws the data on a figure.
        size: Figure size [in].
    """

    number: int
    name: str
    title: str
    compute: Callable[[Inputs], T]
    draw: Callable[[Figure, Inputs, T], None]
    size: tuple[float, float] = (11.0, 9.0)

    @property
    def filename(self) -> str:
        """``figNN_<name>.png``."""
        return f"fig{self.number:02d}_{self.name}.png"


@dataclass(frozen=True)
class WrittenFigure:
    """A figure written to disk with the data it shows.

    Attributes:
        number: Figure number.
        path: The PNG file.
        data: What :attr:`FigureSpec.compute` returned.
    """

    number: int
    path: Path
    data: Any


# --- drawing helpers ---------------------------------------------------------------------------


def _world_axes(ax: Axes, world: World, goals: bool = True, filled: bool = True) -> None:
    """Draw the world on ``ax``: obstacles, goals as ``*``, equal axes in meters.

    Filled spheres are gray disks (outlines only if not ``filled``), hollow ones a black circle.
    """
    for s in world.spheres:
        c, r = s.center[:2], abs(s.radius)
        if s.hollow:
            ax.add_patch(Circle(tuple(c), r, fill=False, edgecolor="black", linewidth=1.2))
        else:
            face = "0.75" if filled else "none"
            ax.add_patch(Circle(tuple(c), r, facecolor=face, edgecolor="0.3", linewidth=1.0))
    if goals:
        for i, g in enumerate(world.goals):
            ax.plot(g[0], g[1], "*", color="gold", markeredgecolor="black", markersize=14)
            ax.annotate(f"g{i + 1}", g[:2], textcoords="offset points", xytext=(4, 8), fontsize=8)
    grid = fd.Grid.over(world, 2)
    ax.set_xlim(grid.x[0], grid.x[-1])
    ax.set_ylim(grid.y[0], grid.y[-1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def draw_sign_samples(fig: Figure, inputs: Inputs, data: tuple[fd.SignSample, ...]) -> None:
    """Figure 1: each sphere with its random points, blue where ``d > 0``, red where ``d < 0``."""
    axes = fig.subplots(1, len(data))
    for ax, sample in zip(np.atleast_1d(axes), data, strict=True):
        _world_axes(ax, World(spheres=(sample.sphere,)), goals=False)
        w = fd.SIGN_HALF_WIDTH
        ax.set_xlim(-w, w)
        ax.set_ylim(-w, w)
        pos = sample.distance > 0.0
        ax.scatter(*sample.points[pos].T, s=14, color="tab:blue", label="d > 0 (free)")
        ax.scatter(*sample.points[~pos].T, s=14, color="tab:red", label="d ≤ 0 (collision)")
        kind = "hollow" if sample.sphere.hollow else "filled"
        ax.set_title(f"{kind} sphere, radius {sample.sphere.radius:g} m")
        ax.legend(loc="upper right", fontsize=8)


def draw_world(fig: Figure, inputs: Inputs, data: World) -> None:
    """Figure 2: the world, goals as ``*`` and the point robot's starts numbered."""
    ax = fig.subplots()
    _world_axes(ax, data)
    for i, s in enumerate(data.starts):
        ax.plot(s[0], s[1], "o", color=START_COLORS[i % len(START_COLORS)])
        ax.annotate(f"s{i + 1}", s[:2], textcoords="offset points", xytext=(5, -10), fontsize=8)


def _norm_image(
    fig: Figure, ax: Axes, x: FloatArray, y: FloatArray, vectors: FloatArray, clip: float, what: str
) -> None:
    """The norm of ``vectors`` (ny, nx, 2) as a log color image, clipped at ``clip``."""
    norm = np.linalg.norm(vectors, axis=-1)
    low = clip * 1e-4
    mesh = ax.pcolormesh(
        x, y, np.ma.masked_invalid(np.clip(norm, low, clip)), norm=LogNorm(low, clip)
    )
    fig.colorbar(mesh, ax=ax, label=f"{what} (clipped at {clip:g})", shrink=0.9)


def _directions(ax: Axes, x: FloatArray, y: FloatArray, vectors: FloatArray) -> None:
    """Unit arrows along ``vectors`` (ny, nx, 2) at the grid ``x`` × ``y``, 0.8 cell long.

    Zero and non-finite vectors are left out.
    """
    norm = np.linalg.norm(vectors, axis=-1)
    ok = np.isfinite(norm) & (norm > 0.0)
    unit = vectors / np.where(ok, norm, 1.0)[..., None]
    cell = float(min(np.diff(x).min(), np.diff(y).min()))
    xx, yy = np.meshgrid(x, y)
    ax.quiver(
        xx[ok],
        yy[ok],
        unit[..., 0][ok],
        unit[..., 1][ok],
        color="white",
        edgecolor="black",
        linewidth=0.3,
        angles="xy",
        scale_units="xy",
        scale=1.0 / (0.8 * cell),
        width=0.0035,
    )


def _arrow_stride(n: int, arrows: int) -> int:
    return max(1, round(n / max(arrows, 1)))


def draw_fields(fig: Figure, inputs: Inputs, data: tuple[fd.FieldData, ...]) -> None:
    """Figures 3–5, 11–13: per field, its value, and its gradient's norm and direction.

    Values and norms are clipped and shown on log color scales; arrows give the direction of
    the gradient.
    """
    axes = np.atleast_2d(fig.subplots(len(data), 2, squeeze=False))
    for row, field in zip(axes, data, strict=True):
        g = field.grid
        value = np.clip(field.value, VALUE_FLOOR, VALUE_CLIP)
        mesh = row[0].pcolormesh(
            g.x, g.y, np.ma.masked_invalid(value), norm=LogNorm(VALUE_FLOOR, VALUE_CLIP)
        )
        fig.colorbar(mesh, ax=row[0], label=f"U (clipped at {VALUE_CLIP:g})")
        row[0].set_title(f"{field.label}: value", fontsize=9)
        _norm_image(fig, row[1], g.x, g.y, field.gradient, GRADIENT_CLIP, "|∇U|")
        k = _arrow_stride(g.x.size, inputs.resolution.arrows)
        _directions(row[1], g.x[::k], g.y[::k], field.gradient[::k, ::k])
        row[1].set_title(f"{field.label}: gradient", fontsize=9)
        for ax in row:
            _world_axes(ax, inputs.world, filled=False)


def draw_paths(fig: Figure, inputs: Inputs, data: tuple[fd.PathSet, ...]) -> None:
    """Figures 6–10, 14, 15: per goal, the tool paths and ``U`` per step (semilog)."""
    goals = data[0].goals
    axes = fig.subplots(2, len(goals), squeeze=False, gridspec_kw={"height_ratios": [3, 2]})
    for col, goal in enumerate(goals):
        top, bottom = axes[0, col], axes[1, col]
        _world_axes(top, inputs.world)
        for style, pset in zip(SET_STYLES, data, strict=False):
            for run in pset.for_goal(goal):
                s = run.scenario.start
                color = START_COLORS[s % len(START_COLORS)]
                res = run.result
                label = f"s{s + 1}: {res.status.value}, {res.steps} steps"
                if len(data) > 1:
                    label = f"ε = {run.scenario.descent.epsilon:g}, {label}"
                top.plot(*res.tool_path.T, style, color=color, linewidth=1.3)
                top.plot(*res.tool_path[0], "o", color=color, markersize=5)
                if res.status is Status.COLLISION:
                    top.plot(*res.tool_path[-1], "x", color="red", markersize=9, mew=2)
                bottom.semilogy(res.potential, style, color=color, label=label, linewidth=1.2)
        top.set_title(
            f"to g{goal + 1} = ({inputs.world.goals[goal, 0]:g}, {inputs.world.goals[goal, 1]:g})"
        )
        bottom.set_xlabel("step")
        bottom.set_ylabel("U")
        bottom.grid(True, which="major", alpha=0.3)
        bottom.legend(fontsize=7, ncol=2 if len(data) > 1 else 1)
    if len(data) > 1:
        handles = [
            Line2D([], [], linestyle=st, color="black", label=p.label)
            for st, p in zip(SET_STYLES, data, strict=False)
        ]
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)


def draw_control_fields(fig: Figure, inputs: Inputs, data: tuple[fd.ControlField, ...]) -> None:
    """Figure 16: the norm of ``u*(x)`` (clipped, log colors) and its direction as arrows."""
    axes = fig.subplots(1, len(data), squeeze=False)[0]
    for ax, field in zip(axes, data, strict=True):
        g = field.grid
        _norm_image(fig, ax, g.x, g.y, field.velocity, CONTROL_CLIP, "|u*| [m/s]")
        _directions(ax, g.x, g.y, field.velocity)
        _world_axes(ax, inputs.world)
        ax.set_title(field.label, fontsize=9)


def draw_arm(fig: Figure, inputs: Inputs, data: tuple[fd.ArmPanel, ...]) -> None:
    """Figure 17: per start, the link outlines along the plan; last panel, ``U`` per step."""
    n = len(data) + 1
    cols = 3
    axes = fig.subplots((n + cols - 1) // cols, cols, squeeze=False).ravel()
    for ax, panel in zip(axes, data, strict=False):
        _world_axes(ax, inputs.world)
        res = panel.run.result
        k = len(panel.frames)
        for i in range(k):
            alpha = 0.15 + 0.85 * (i + 1) / k
            for outline, color in zip((panel.link1[i], panel.link2[i]), LINK_COLORS, strict=True):
                ax.add_patch(
                    Polygon(
                        outline,
                        closed=True,
                        facecolor=color,
                        edgecolor="black",
                        alpha=alpha,
                        linewidth=0.4,
                    )
                )
        ax.plot(*res.tool_path.T, color="#d6246e", linewidth=1.0)
        s = panel.run.scenario.start
        theta = inputs.world.theta_starts[s]
        ax.set_title(
            f"start {s + 1}: θ = ({theta[0]:.3f}, {theta[1]:.3f}) rad\n"
            f"{res.status.value}, {res.steps} steps, final distance {res.final_distance:.3g} m",
            fontsize=8,
        )
    last = axes[len(data)]
    for panel in data:
        s = panel.run.scenario.start
        last.semilogy(
            panel.run.result.potential,
            color=START_COLORS[s % len(START_COLORS)],
            label=f"start {s + 1}",
        )
    last.set_xlabel("step")
    last.set_ylabel("U")
    last.set_title("U per step", fontsize=9)
    last.grid(True, alpha=0.3)
    last.legend(fontsize=7)
    for ax in axes[n:]:
        ax.set_visible(False)


def draw_fallback(fig: Figure, inputs: Inputs, data: tuple[fd.PathSet, fd.PathSet]) -> None:
    """Figure 19: the stalled local plans to g1 beside the fallback's plans from the same starts."""
    axes = fig.subplots(1, 2, squeeze=False)[0]
    for ax, pset in zip(axes, data, strict=True):
        _world_axes(ax, inputs.world)
        for run in pset.runs:
            s = run.scenario.start
            color = START_COLORS[s % len(START_COLORS)]
            res = run.result
            label = f"s{s + 1}: {res.status.value}, {res.final_distance:.3g} m from g1"
            ax.plot(*res.tool_path.T, "-", color=color, linewidth=1.3, label=label)
            ax.plot(*res.tool_path[0], "o", color=color, markersize=5)
            ax.plot(*res.tool_path[-1], "s", color=color, markersize=4)
        ax.set_title(pset.label, fontsize=9)
        ax.legend(fontsize=7, loc="lower left")


def draw_success_map(fig: Figure, inputs: Inputs, data: fd.SuccessMap) -> None:
    """Figure 18: per shape, the α × ε cells colored by the fraction of plans that arrive."""
    grid = data.sweep.grid
    axes = fig.subplots(1, len(grid.shapes), squeeze=False)[0]
    image = None
    for ax, shape, fraction in zip(axes, grid.shapes, data.fraction, strict=True):
        image = ax.imshow(fraction, cmap="viridis", vmin=0.0, vmax=1.0, origin="lower")
        for (row, col), value in np.ndenumerate(fraction):
            color = "black" if value > 0.6 else "white"
            ax.text(col, row, f"{value:.0%}", ha="center", va="center", fontsize=8, color=color)
        ax.set_xticks(range(len(grid.epsilons)), [f"{e:g}" for e in grid.epsilons])
        ax.set_yticks(
            range(len(grid.repulsive_weights)), [f"{a:g}" for a in grid.repulsive_weights]
        )
        ax.set_xlabel("step size ε")
        ax.set_ylabel("repulsive weight α")
        ax.set_title(shape.value)
    if image is not None:
        fig.colorbar(image, ax=list(axes), label="fraction of start × goal plans reaching the goal")


# --- the figures -------------------------------------------------------------------------------


def _attractive_fields(inputs: Inputs) -> tuple[fd.FieldData, ...]:
    grid = inputs.grid()
    return tuple(
        fd.potential_field(Attractive(inputs.goal3(1), shape), grid, f"U_attr {shape.value}, g2")
        for shape in (Shape.CONIC, Shape.QUADRATIC)
    )


def _repulsive_field(inputs: Inputs) -> tuple[fd.FieldData, ...]:
    label = "Σ U_rep, influence 1 m"
    return (fd.potential_field(Repulsive(inputs.world), inputs.grid(), label),)


def _total_fields(inputs: Inputs, shape: Shape, weight: float) -> tuple[fd.FieldData, ...]:
    grid = inputs.grid()
    out = []
    for goal in range(len(inputs.world.goals)):
        pot: Potential = Total(
            Attractive(inputs.goal3(goal), shape), Repulsive(inputs.world), weight
        )
        out.append(fd.potential_field(pot, grid, f"U {shape.value}, α = {weight:g}, g{goal + 1}"))
    return tuple(out)


def _paths(
    inputs: Inputs, sets: tuple[fd.ParameterSet, ...], planner: str = "potential"
) -> tuple[fd.PathSet, ...]:
    return tuple(fd.path_set(inputs.world, inputs.point, p, planner) for p in sets)


def _control_fields(inputs: Inputs) -> tuple[fd.ControlField, ...]:
    grid = inputs.grid(inputs.resolution.control_grid)
    return tuple(
        fd.control_field(inputs.world, inputs.point, goal, grid)
        for goal in range(len(inputs.world.goals))
    )


def _arm(inputs: Inputs) -> tuple[fd.ArmPanel, ...]:
    return fd.arm_panels(inputs.world, inputs.arm, fd.ARM_GRADIENT)


def _success_map(inputs: Inputs) -> fd.SuccessMap:
    return fd.success_map(inputs.world, inputs.point)


def _sign(inputs: Inputs) -> tuple[fd.SignSample, ...]:
    return fd.sign_samples()


def _fallback(inputs: Inputs) -> tuple[fd.PathSet, fd.PathSet]:
    return fd.fallback_paths(inputs.world, inputs.point)


def _world(inputs: Inputs) -> World:
    return inputs.world


_FIELD_CLIP = (
    f"values clipped at {VALUE_CLIP:g}, gradient norms at {GRADIENT_CLIP:g}, log colors; "
    "arrows: gradient direction"
)
_PATHS = "Gradient planner, point robot, 5 starts to g1 and g2"

FIGURES: tuple[FigureSpec[Any], ...] = (
    FigureSpec(
        1,
        "sphere_distance_sign",
        f"Signed distance: filled and hollow unit spheres, {fd.SIGN_SAMPLES} random points "
        f"(seed {fd.SIGN_SEED})",
        _sign,
        draw_sign_samples,
        (11.0, 5.5),
    ),
    FigureSpec(
        2,
        "sphere_world",
        "The sphere world: obstacles, goals (*) and starts",
        _world,
        draw_world,
        (7.5, 7.5),
    ),
    FigureSpec(
        3,
        "attractive_potential",
        f"Attractive potential to g2: conic and quadratic ({_FIELD_CLIP})",
        _attractive_fields,
        draw_fields,
    ),
    FigureSpec(
        4,
        "repulsive_potential",
        f"Repulsive potential ({_FIELD_CLIP})",
        _repulsive_field,
        draw_fields,
        (11.0, 5.0),
    ),
    FigureSpec(
        5,
        "total_potential",
        f"Total potential, quadratic, α = 1 ({_FIELD_CLIP})",
        partial(_total_fields, shape=Shape.QUADRATIC, weight=1.0),
        draw_fields,
    ),
    FigureSpec(
        6,
        "paths_conic_eps0.01",
        f"{_PATHS}: {fd.describe(fd.CONIC_FINE)}",
        partial(_paths, sets=(fd.CONIC_FINE,)),
        draw_paths,
    ),
    FigureSpec(
        7,
        "paths_conic_eps0.1",
        f"{_PATHS}: {fd.describe(fd.CONIC_COARSE)}",
        partial(_paths, sets=(fd.CONIC_COARSE,)),
        draw_paths,
    ),
    FigureSpec(
        8,
        "paths_quadratic_alpha0.1",
        f"{_PATHS}: {fd.describe(fd.POINT_GRADIENT)}",
        partial(_paths, sets=(fd.POINT_GRADIENT,)),
        draw_paths,
    ),
    FigureSpec(
        9,
        "paths_quadratic_alpha50",
        f"{_PATHS}: {fd.describe(fd.QUADRATIC_STRONG)}",
        partial(_paths, sets=(fd.QUADRATIC_STRONG,)),
        draw_paths,
    ),
    FigureSpec(
        10,
        "paths_quadratic_alpha50_eps0.02",
        f"{_PATHS}: {fd.describe(fd.QUADRATIC_STRONG_COARSE)}",
        partial(_paths, sets=(fd.QUADRATIC_STRONG_COARSE,)),
        draw_paths,
    ),
    FigureSpec(
        11,
        "total_conic_alpha0.1",
        f"Total potential, conic, α = 0.1 ({_FIELD_CLIP})",
        partial(_total_fields, shape=Shape.CONIC, weight=0.1),
        draw_fields,
    ),
    FigureSpec(
        12,
        "total_quadratic_alpha0.1",
        f"Total potential, quadratic, α = 0.1 ({_FIELD_CLIP})",
        partial(_total_fields, shape=Shape.QUADRATIC, weight=0.1),
        draw_fields,
    ),
    FigureSpec(
        13,
        "total_quadratic_alpha50",
        f"Total potential, quadratic, α = 50 ({_FIELD_CLIP})",
        partial(_total_fields, shape=Shape.QUADRATIC, weight=50.0),
        draw_fields,
    ),
    FigureSpec(
        14,
        "paths_quadratic_alpha50_eps_compared",
        f"{_PATHS}: quadratic, α = 50, ε = 0.02 (dashed) fails from some starts, "
        "ε = 0.01 (solid) succeeds",
        partial(_paths, sets=(fd.QUADRATIC_STRONG, fd.QUADRATIC_STRONG_COARSE)),
        draw_paths,
        (11.0, 10.0),
    ),
    FigureSpec(
        15,
        "paths_clfcbf",
        f"CLF-CBF planner, point robot, 5 starts to g1 and g2: "
        f"{fd.describe(fd.POINT_CLFCBF)}, c_V = c_h = 1, m = α",
        partial(_paths, sets=(fd.POINT_CLFCBF,), planner="clfcbf"),
        draw_paths,
    ),
    FigureSpec(
        16,
        "clfcbf_control_field",
        f"CLF-CBF control u*(x), quadratic, α = 1 (norm clipped at {CONTROL_CLIP:g} m/s, log "
        "colors; arrows: direction)",
        _control_fields,
        draw_control_fields,
        (13.0, 6.0),
    ),
    FigureSpec(
        17,
        "two_link_paths",
        f"Two-link arm, gradient planner to g2: {fd.describe(fd.ARM_GRADIENT)}; "
        f"link outlines at {fd.ARM_FRAMES} configurations along each plan",
        _arm,
        draw_arm,
        (13.0, 9.0),
    ),
    FigureSpec(
        18,
        "sweep_success_map",
        "Gradient planner, point robot, 5 starts × 2 goals per cell: share of plans that end "
        f"within {fd.SUCCESS_MAP_GRID.goal_tolerance:g} m of the goal "
        f"({fd.SUCCESS_MAP_GRID.nb_steps} steps)",
        _success_map,
        draw_success_map,
        (12.0, 5.5),
    ),
    FigureSpec(
        19,
        "fallback_alpha50",
        f"{_PATHS.replace(' and g2', '')} at α = 50: stalled before g1 (left); the same "
        "requests with fallback, answered by RRT-Connect (right)",
        _fallback,
        draw_fallback,
        (13.0, 6.5),
    ),
)
"""Figures 1–19 of the report, in order."""


def figure(number: int) -> FigureSpec[Any]:
    """The spec of figure ``number``.

    Raises:
        KeyError: No such figure.
    """
    for spec in FIGURES:
        if spec.number == number:
            return spec
    raise KeyError(f"no figure {number}; figures are 1–{len(FIGURES)}")


def render(spec: FigureSpec[T], inputs: Inputs, data: T, path: Path) -> Path:
    """Draw ``data`` with ``spec``'s helper and save it as PNG.

    Returns:
        ``path``.
    """
    fig = plt.figure(figsize=spec.size, layout="constrained")
    try:
        spec.draw(fig, inputs, data)
        fig.suptitle(f"Figure {spec.number}. {spec.title}", fontsize=10)
        fig.savefig(path, dpi=inputs.resolution.dpi)
    finally:
        plt.close(fig)
    return path


def write_figures(
    out: Path = DEFAULT_OUT,
    resolution: Resolution = FULL,
    numbers: Sequence[int] | None = None,
    console: Console | None = None,
) -> list[WrittenFigure]:
    """Compute and write figures as ``out/figNN_<name>.png``, with a progress bar.

    Args:
        out: Destination folder, created if missing.
        resolution: Grid sizes and DPI.
        numbers: Which figures (all by default).
        console: Where the progress bar goes (standard error by default).

    Returns:
        Each figure written with its data.
    """
    specs = [figure(n) for n in numbers] if numbers else list(FIGURES)
    out.mkdir(parents=True, exist_ok=True)
    inputs = Inputs.load(resolution)
    written = []
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    console = console or Console(stderr=True)
    with Progress(*columns, console=console) as progress:
        task = progress.add_task("figures", total=len(specs))
        for spec in specs:
            progress.update(task, description=f"figure {spec.number:2d} {spec.name}")
            data = spec.compute(inputs)
            path = render(spec, inputs, data, out / spec.filename)
            written.append(WrittenFigure(spec.number, path, data))
            progress.advance(task)
        progress.update(task, description="figures")
    console.print(f"wrote {len(written)} figures to {out}", soft_wrap=True)
    return written
