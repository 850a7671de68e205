"""The visual scene as plain data (paper §II.D.1).

The paper builds its world from "arbitrary primitives, such as a textured ground surface or a
wall with a checkered pattern" and renders it with Open Scene Graph. Here a :class:`Scene` is
a JSON-able pydantic model — a sky plus a list of analytic primitives — that
:func:`compile_scene` turns into flat arrays for the ray-casting kernel of
:mod:`flycore.render`. A scenario file holds it under the key ``scene``.

Frames and units. Every position is in the world frame (m, z up, ``docs/conventions.md``);
angles are in rad; colours are linear RGB in 0..1.

Primitives (``kind``):

* ``plane`` — a point, a normal and a texture; unbounded, or a rectangle when ``extent`` is
  given (walls, a thin overhead stripe). Seen from both sides.
* ``box`` — axis-aligned, six one-sided rectangles: ``inside=True`` (a room) draws each face
  only from its inner side, ``inside=False`` (an object) only from its outer side (so from
  outside a room one sees the inside of its far walls, and from inside an object nothing).
* ``cylinder`` — vertical axis, open ends (the drum); the nearest wall is drawn, so from inside
  one sees the inner surface.

Texture coordinates ``(u, v)`` (m):

* plane: ``u = (q − point)·û``, ``v = (q − point)·v̂`` with the in-plane orthonormal basis
  ``û`` (``u_axis`` projected on the plane; default world +x projected, or world +y when the
  normal is along x) and ``v̂ = n̂ × û``. A box face uses the rule with its outward normal.
* cylinder: ``u = radius · azimuth`` (azimuth in [0, 2π) from world +x towards +y about the
  axis), ``v = z``.

Textures (``kind``): ``solid``; ``checker`` (square side ``size``); ``sine_grating`` and
``square_grating`` (``period`` along the wave vector ``(cos orientation, sin orientation)`` in
the ``(u, v)`` basis, so ``orientation = 0`` gives bars parallel to ``v̂``); ``stripes``
(cylinders only: ``n_stripes`` dark/light pairs around the axis, bars vertical); ``random``
(cells of side ``cell_size``, each one of the two colours — or a uniform blend of them when
``grey_levels`` — drawn from a hash of the cell index and ``seed``, so no texture is stored).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Vector = tuple[float, float, float]
Unit = Annotated[float, Field(ge=0.0, le=1.0)]
Color = tuple[Unit, Unit, Unit]
Length = Annotated[float, Field(gt=0.0, le=1.0e4)]  # m; bounded so the kernel never sees inf

BLACK: Color = (0.0, 0.0, 0.0)
WHITE: Color = (1.0, 1.0, 1.0)
BLUE: Color = (0.0, 0.0, 1.0)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _finite(v: Vector) -> Vector:
    if not all(math.isfinite(x) and abs(x) <= 1.0e4 for x in v):
        raise ValueError("each component must be finite and within ±1e4 m")
    return v


def _unit(v: Vector) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError("must be a non-zero finite vector")
    return a / n


# --------------------------------------------------------------------------- textures


class SolidTexture(_Model):
    """One colour."""

    kind: Literal["solid"] = "solid"
    color: Color = (0.5, 0.5, 0.5)


class CheckerTexture(_Model):
    """Squares of side ``size`` (m), ``colors[0]`` where ⌊u/size⌋ + ⌊v/size⌋ is even."""

    kind: Literal["checker"] = "checker"
    size: Length
    colors: tuple[Color, Color] = (BLACK, WHITE)


class SineGratingTexture(_Model):
    """``c0 + m (c1 − c0)``, ``m = ½(1 + sin(2π w/period + phase))``, w along the wave vector."""

    kind: Literal["sine_grating"] = "sine_grating"
    period: Length
    orientation: float = Field(0.0, ge=-4 * math.pi, le=4 * math.pi)  # rad from û
    phase: float = Field(0.0, ge=-4 * math.pi, le=4 * math.pi)  # rad
    colors: tuple[Color, Color] = (BLACK, WHITE)


class SquareGratingTexture(_Model):
    """Like the sine grating, thresholded: ``c0`` where the sine is ≥ 0, else ``c1``."""

    kind: Literal["square_grating"] = "square_grating"
    period: Length
    orientation: float = Field(0.0, ge=-4 * math.pi, le=4 * math.pi)
    phase: float = Field(0.0, ge=-4 * math.pi, le=4 * math.pi)
    colors: tuple[Color, Color] = (BLACK, WHITE)


class StripesTexture(_Model):
    """``n_stripes`` vertical dark/light pairs around a cylinder (period 2π/n_stripes rad)."""

    kind: Literal["stripes"] = "stripes"
    n_stripes: int = Field(ge=1, le=10_000)
    colors: tuple[Color, Color] = (BLACK, WHITE)


class RandomTexture(_Model):
    """Square cells of side ``cell_size`` (m) with a colour drawn from a hash of (cell, seed)."""

    kind: Literal["random"] = "random"
    cell_size: Length
    seed: int = Field(0, ge=0, le=2**31 - 1)
    grey_levels: bool = False  # False: each cell is colors[0] or colors[1]; True: a blend
    colors: tuple[Color, Color] = (BLACK, WHITE)


Texture = Annotated[
    SolidTexture
    | CheckerTexture
    | SineGratingTexture
    | SquareGratingTexture
    | StripesTexture
    | RandomTexture,
    Field(discriminator="kind"),
]


def _no_stripes(texture: Texture) -> Texture:
    if texture.kind == "stripes":
        raise ValueError("'stripes' is defined only on a cylinder (it counts stripes around it)")
    return texture


# --------------------------------------------------------------------------- primitives


class Rectangle(_Model):
    """A finite extent on a plane: ``centre`` (world, m, on the plane) and half-sizes along û, v̂."""

    centre: Vector
    half_sizes: tuple[Length, Length]

    check_centre = field_validator("centre")(_finite)


def plane_basis(normal: Vector, u_axis: Vector | None = None) -> tuple[np.ndarray, ...]:
    """Unit normal and in-plane orthonormal texture basis ``(n̂, û, v̂)``, ``v̂ = n̂ × û``.

    ``û`` is ``u_axis`` (default world +x, or world +y when the normal is along x) projected
    on the plane and normalised.
    """
    n = _unit(normal)
    if u_axis is None:
        u_axis = (1.0, 0.0, 0.0) if abs(n[0]) < 1.0 - 1e-6 else (0.0, 1.0, 0.0)
    a = np.asarray(u_axis, dtype=float)
    u = a - (a @ n) * n
    un = float(np.linalg.norm(u))
    if un < 1e-9 * max(1.0, float(np.linalg.norm(a))):
        raise ValueError("u_axis must not be parallel to the normal")
    u = u / un
    return n, u, np.cross(n, u)


class PlanePrimitive(_Model):
    """A plane through ``point`` (m) with ``normal``; a rectangle if ``extent`` is given."""

    kind: Literal["plane"] = "plane"
    point: Vector = (0.0, 0.0, 0.0)
    normal: Vector = (0.0, 0.0, 1.0)
    u_axis: Vector | None = None
    texture: Texture = SolidTexture()
    extent: Rectangle | None = None

    check_point = field_validator("point")(_finite)
    check_texture = field_validator("texture")(_no_stripes)

    @field_validator("normal")
    @classmethod
    def _normal_nonzero(cls, v: Vector) -> Vector:
        _finite(v)
        _unit(v)
        return v

    @model_validator(mode="after")
    def _extent_on_plane(self) -> PlanePrimitive:
        n, _, _ = plane_basis(self.normal, self.u_axis)  # also checks u_axis
        if self.extent is not None:
            off = float((np.asarray(self.extent.centre) - np.asarray(self.point)) @ n)
            if abs(off) > 1e-9 + 1e-9 * float(np.abs(self.point).max()):
                raise ValueError(f"extent.centre lies {off:.3g} m off the plane")
        return self


class BoxPrimitive(_Model):
    """Axis-aligned box; ``inside=True`` shows the faces seen from inside (a room)."""

    kind: Literal["box"] = "box"
    centre: Vector = (0.0, 0.0, 0.0)
    half_sizes: tuple[Length, Length, Length]
    texture: Texture = SolidTexture()
    inside: bool = False

    check_centre = field_validator("centre")(_finite)
    check_texture = field_validator("texture")(_no_stripes)


class CylinderPrimitive(_Model):
    """Vertical open cylinder, axis through ``centre`` (x, y in m), z in [z_min, z_max]."""

    kind: Literal["cylinder"] = "cylinder"
    centre: tuple[float, float] = (0.0, 0.0)
    radius: Length
    z_min: float = Field(ge=-1.0e4, le=1.0e4)
    z_max: float = Field(ge=-1.0e4, le=1.0e4)
    texture: Texture = SolidTexture()

    @model_validator(mode="after")
    def _z_range(self) -> CylinderPrimitive:
        if not self.z_max > self.z_min:
            raise ValueError(f"z_max ({self.z_max}) must exceed z_min ({self.z_min})")
        return self


Primitive = Annotated[
    PlanePrimitive | BoxPrimitive | CylinderPrimitive, Field(discriminator="kind")
]


class Sky(_Model):
    """Background colour where no primitive is hit.

    Above the horizon the colour runs linearly in sin(elevation) from ``horizon_color``
    (default ``color``) to ``color`` at the zenith; below it, ``ground_color`` if given,
    otherwise the same law mirrored.
    """

    color: Color = (0.75, 0.75, 0.75)
    horizon_color: Color | None = None
    ground_color: Color | None = None


class Scene(_Model):
    """A sky and a list of primitives; ``model_dump()`` gives the scenario file's ``scene``."""

    sky: Sky = Sky()
    primitives: list[Primitive] = Field(default_factory=list, max_length=256)


# --------------------------------------------------------------------------- compilation

# Primitive codes of the kernel.
PRIM_RECT = 0  # plane or rectangle
PRIM_CYLINDER = 1
# Texture codes of the kernel.
TEX_SOLID, TEX_CHECKER, TEX_SINE, TEX_SQUARE, TEX_RANDOM, TEX_RANDOM_GREY = range(6)
UNBOUNDED = 1.0e30  # half-size of an unbounded plane (kept finite: the kernel uses fastmath)


class CompiledScene(NamedTuple):
    """Flat arrays for the ray-casting kernel (row k describes primitive k).

    prim_kind : (P,) int32, ``PRIM_RECT`` or ``PRIM_CYLINDER``.
    geom : (P, 17) float64. Rect: point(0:3), n̂(3:6), û(6:9), v̂(9:12), extent centre in
        (u, v) (12:14), half-sizes (14:16, ``UNBOUNDED`` if none), one-sided flag (16: rays
        hit only when d·n̂ < 0). Cylinder: centre x, y (0:2), radius (2), z_min, z_max (3:5).
    tex_kind : (P,) int32 texture code.
    tex_param : (P, 4) float64: scale (size, period or cell, m), cos and sin of orientation,
        phase (rad) or seed.
    tex_color : (P, 2, 3) float64 the two colours.
    sky : (10,) float64: zenith colour, horizon colour, ground colour, has-ground flag.
    """

    prim_kind: np.ndarray
    geom: np.ndarray
    tex_kind: np.ndarray
    tex_param: np.ndarray
    tex_color: np.ndarray
    sky: np.ndarray


def _texture_row(tex: Texture, radius: float = 0.0) -> tuple[int, list[float], list[Color]]:
    if tex.kind == "solid":
        return TEX_SOLID, [1.0, 1.0, 0.0, 0.0], [tex.color, tex.color]
    two = list(tex.colors)
    if tex.kind == "checker":
        return TEX_CHECKER, [tex.size, 1.0, 0.0, 0.0], two
    if tex.kind in ("sine_grating", "square_grating"):
        code = TEX_SINE if tex.kind == "sine_grating" else TEX_SQUARE
        o = tex.orientation
        return code, [tex.period, math.cos(o), math.sin(o), tex.phase], two
    if tex.kind == "stripes":  # a square wave in u = radius·azimuth, n periods per turn
        return TEX_SQUARE, [2.0 * math.pi * radius / tex.n_stripes, 1.0, 0.0, 0.0], two
    code = TEX_RANDOM_GREY if tex.grey_levels else TEX_RANDOM
    return code, [tex.cell_size, 1.0, 0.0, float(tex.seed)], two


def _rect_row(point, normal, u_axis, extent_centre, half_sizes, one_sided) -> list[float]:
    n, u, v = plane_basis(normal, u_axis)
    p = np.asarray(point, dtype=float)
    if extent_centre is None:
        cu = cv = 0.0
        hu = hv = UNBOUNDED
    else:
        d = np.asarray(extent_centre, dtype=float) - p
        cu, cv = float(d @ u), float(d @ v)
        hu, hv = half_sizes
    return [*p, *n, *u, *v, cu, cv, hu, hv, 1.0 if one_sided else 0.0]


def compile_scene(scene: Scene) -> CompiledScene:
    """Flatten ``scene`` into the arrays of :class:`CompiledScene` (a box becomes six rects)."""
    kinds: list[int] = []
    geoms: list[list[float]] = []
    texs: list[tuple[int, list[float], list[Color]]] = []
    for prim in scene.primitives:
        if prim.kind == "plane":
            ext = prim.extent
            geoms.append(
                _rect_row(
                    prim.point,
                    prim.normal,
                    prim.u_axis,
                    None if ext is None else ext.centre,
                    None if ext is None else ext.half_sizes,
                    False,
                )
            )
            kinds.append(PRIM_RECT)
            texs.append(_texture_row(prim.texture))
        elif prim.kind == "box":
            c = np.asarray(prim.centre, dtype=float)
            h = np.asarray(prim.half_sizes, dtype=float)
            for axis in range(3):
                for sign in (1.0, -1.0):
                    n_out = np.zeros(3)
                    n_out[axis] = sign
                    others = [a for a in range(3) if a != axis]
                    _, u, v = plane_basis(tuple(n_out))
                    # half-sizes along û, v̂ (each an axis of the box other than `axis`)
                    hu = float(sum(abs(u[a]) * h[a] for a in others))
                    hv = float(sum(abs(v[a]) * h[a] for a in others))
                    centre = c + h[axis] * n_out
                    row = _rect_row(centre, tuple(n_out), None, centre, (hu, hv), True)
                    if prim.inside:  # visible side faces inward: flip the culling normal only
                        row[3:6] = (-n_out).tolist()
                        # keep (û, v̂) of the outward rule so the texture is the same either way
                    geoms.append(row)
                    kinds.append(PRIM_RECT)
                    texs.append(_texture_row(prim.texture))
        else:
            row = [prim.centre[0], prim.centre[1], prim.radius, prim.z_min, prim.z_max]
            geoms.append(row + [0.0] * (17 - len(row)))
            kinds.append(PRIM_CYLINDER)
            texs.append(_texture_row(prim.texture, prim.radius))
    n_prim = len(kinds)
    sky = scene.sky
    sky_row = [
        *sky.color,
        *(sky.horizon_color or sky.color),
        *(sky.ground_color or (0.0, 0.0, 0.0)),
        0.0 if sky.ground_color is None else 1.0,
    ]
    return CompiledScene(
        prim_kind=np.asarray(kinds, dtype=np.int32).reshape(n_prim),
        geom=np.asarray(geoms, dtype=np.float64).reshape(n_prim, 17),
        tex_kind=np.asarray([t[0] for t in texs], dtype=np.int32).reshape(n_prim),
        tex_param=np.asarray([t[1] for t in texs], dtype=np.float64).reshape(n_prim, 4),
        tex_color=np.asarray([t[2] for t in texs], dtype=np.float64).reshape(n_prim, 2, 3),
        sky=np.asarray(sky_row, dtype=np.float64),
    )


# --------------------------------------------------------------------------- demo scenes

GROUND_COLORS: tuple[Color, Color] = ((0.20, 0.30, 0.12), (0.55, 0.50, 0.30))  # earth, grass


def open_field(cell_size: float = 0.05, seed: int = 1, checker: bool = False) -> Scene:
    """Flat textured ground (z = 0) under a sky fading from pale horizon to blue zenith.

    ``cell_size`` (m) is the random cell (or checker square) of the ground texture.
    """
    tex: Texture = (
        CheckerTexture(size=cell_size, colors=GROUND_COLORS)
        if checker
        else RandomTexture(cell_size=cell_size, seed=seed, grey_levels=True, colors=GROUND_COLORS)
    )
    return Scene(
        sky=Sky(color=(0.35, 0.55, 0.90), horizon_color=(0.85, 0.88, 0.92)),
        primitives=[PlanePrimitive(point=(0, 0, 0), normal=(0, 0, 1), texture=tex)],
    )


def drum(
    radius: float = 0.1,
    n_stripes: int = 12,
    height: float = 0.4,
    pattern: Literal["stripes", "checker"] = "stripes",
) -> Scene:
    """A drum of vertical black/white stripes (or checks) around the origin, grey elsewhere.

    ``n_stripes`` dark/light pairs around the drum: the default 12 gives a 30° period, over
    four times the inter-ommatidial angle Δφ = 6.8° (paper §II.C.1), so the eye resolves it
    without aliasing. The drum spans z in ±height/2 (m); floor and ceiling are left as a
    uniform grey sky, which carries no motion signal.
    """
    if pattern == "stripes":
        tex: Texture = StripesTexture(n_stripes=n_stripes)
    else:  # squares of one stripe width, so n_stripes pairs fit around exactly
        tex = CheckerTexture(size=math.pi * radius / n_stripes)
    return Scene(
        sky=Sky(color=(0.5, 0.5, 0.5)),
        primitives=[
            CylinderPrimitive(radius=radius, z_min=-height / 2, z_max=height / 2, texture=tex)
        ],
    )


def tunnel(
    width: float = 0.05,
    length: float = 1.0,
    height: float = 0.05,
    wall_checker: float = 0.005,
    stripe_width: float = 0.006,
) -> Scene:
    """A tunnel along world +x (paper §II.E.5 and Fig. 8): x in [0, length], y in ±width/2.

    Ground (z = 0, a green/brown checker, unbounded), two black/white checkered side walls
    (squares of ``wall_checker`` m, z in [0, height]) and a thin blue overhead stripe of width
    ``stripe_width`` (m) on the ceiling plane z = height along the centre line y = 0, from
    which the fly estimates its heading. The top is otherwise open to a pale grey sky (not
    blue, so only the stripe is blue-dominant). Both walls share one texture basis
    (û = +x, v̂ = +z), so the tunnel is mirror-symmetric about y = 0.
    """
    walls = CheckerTexture(size=wall_checker)
    prims: list[Primitive] = [
        PlanePrimitive(
            point=(0, 0, 0),
            normal=(0, 0, 1),
            texture=CheckerTexture(size=wall_checker * 2, colors=GROUND_COLORS),
        )
    ]
    for side in (1.0, -1.0):
        y = side * width / 2
        prims.append(
            PlanePrimitive(
                point=(0.0, y, 0.0),
                normal=(0.0, -1.0, 0.0),
                texture=walls,
                extent=Rectangle(
                    centre=(length / 2, y, height / 2), half_sizes=(length / 2, height / 2)
                ),
            )
        )
    prims.append(
        PlanePrimitive(
            point=(0.0, 0.0, height),
            normal=(0.0, 0.0, -1.0),
            texture=SolidTexture(color=BLUE),
            extent=Rectangle(
                centre=(length / 2, 0.0, height), half_sizes=(length / 2, stripe_width / 2)
            ),
        )
    )
    return Scene(sky=Sky(color=(0.8, 0.8, 0.8)), primitives=prims)
