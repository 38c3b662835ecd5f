"""Terrain for the MuJoCo physics check (issue 12): flat, slope, rough heightfield, friction.

A terrain spec is a comma-separated list of parts, each part once at most:

- ``flat`` -- the default: a level plane;
- ``slope:DEG`` -- walking uphill at ``DEG`` degrees (-30 .. 30; negative walks downhill);
- ``rough:MM`` -- a heightfield whose heights are uniform random in ``[0, MM]`` (peak to
  peak ``MM`` mm, 0 < MM <= 50) on a 20 mm grid, from a fixed seed (``rough:MM:SEED``
  chooses another seed);
- ``mu:F`` -- the foot-floor friction coefficient (0 < F <= 5).

Examples: ``flat``, ``slope:5``, ``rough:8``, ``rough:8,mu:0.6``, ``slope:5,mu:0.5``.

How a slope is modelled: the floor stays the model's ``z = 0`` plane and gravity is
tilted by ``DEG`` about the world y axis, so that the direction of travel (+x) is
uphill.  For a uniform slope this is the same mechanics as a tilted floor under
vertical gravity, in the floor's own frame: heights, roll, pitch and displacement are
then measured along and across the slope, and the robot starts level on it.  The
terrain tests measure the angle between the floor normal and ``-gravity``.

Units: mm and degrees in specs, SI (m) inside MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codegen.errors import ParameterError

MM = 1e-3
ROUGH_CELL_MM = 20.0  #: grid spacing of the rough heightfield, mm
ROUGH_X_RANGE_MM = (-1000.0, 3000.0)  #: extent of the heightfield along the walk (world x), mm
ROUGH_Y_HALF_MM = 700.0  #: half width of the heightfield across the walk, mm
ROUGH_DEFAULT_SEED = 12  #: the fixed seed of ``rough:MM``
MAX_SLOPE_DEG = 30.0
MAX_ROUGH_MM = 50.0
MAX_MU = 5.0
GRAVITY = 9.81  #: m/s²


@dataclass(frozen=True)
class Terrain:
    """A parsed terrain: slope (deg, uphill positive), roughness (peak-to-peak mm, 0 = none), seed, friction."""

    spec: str = "flat"
    slope_deg: float = 0.0
    rough_mm: float = 0.0
    seed: int = ROUGH_DEFAULT_SEED
    mu: float | None = None  #: friction coefficient; None = the robot file's physics.friction

    @property
    def gravity(self) -> tuple[float, float, float]:
        """Gravity in the floor frame, m/s²: tilted so that +x is uphill by :attr:`slope_deg`."""
        a = math.radians(self.slope_deg)
        return (-GRAVITY * math.sin(a), 0.0, -GRAVITY * math.cos(a))

    def heights_mm(self) -> np.ndarray:
        """Heightfield elevations, mm, shape (rows along y, columns along x); zeros(0, 0) for a smooth floor."""
        if self.rough_mm <= 0:
            return np.zeros((0, 0))
        ncol = int(round((ROUGH_X_RANGE_MM[1] - ROUGH_X_RANGE_MM[0]) / ROUGH_CELL_MM)) + 1
        nrow = int(round(2 * ROUGH_Y_HALF_MM / ROUGH_CELL_MM)) + 1
        rng = np.random.default_rng(self.seed)
        h = rng.uniform(0.0, 1.0, size=(nrow, ncol))
        h = (h - h.min()) / (h.max() - h.min())  # exactly 0 .. 1: the amplitude is exactly rough_mm
        return h * self.rough_mm

    def ground_height_mm(self, x_mm: np.ndarray, y_mm: np.ndarray) -> np.ndarray:
        """Floor height under world points (mm): bilinear in the heightfield grid (0 on a smooth floor)."""
        x = np.asarray(x_mm, dtype=float)
        y = np.asarray(y_mm, dtype=float)
        if self.rough_mm <= 0:
            return np.zeros(np.broadcast(x, y).shape)
        h = self.heights_mm()
        nrow, ncol = h.shape
        fx = np.clip((x - ROUGH_X_RANGE_MM[0]) / ROUGH_CELL_MM, 0, ncol - 1 - 1e-9)
        fy = np.clip((y + ROUGH_Y_HALF_MM) / ROUGH_CELL_MM, 0, nrow - 1 - 1e-9)
        i, j = np.floor(fy).astype(int), np.floor(fx).astype(int)
        u, v = fx - j, fy - i
        return ((1 - u) * (1 - v) * h[i, j] + u * (1 - v) * h[i, j + 1]
                + (1 - u) * v * h[i + 1, j] + u * v * h[i + 1, j + 1])

    @property
    def top_mm(self) -> float:
        """Highest point of the floor, mm (the robot starts above it)."""
        return float(self.rough_mm)

    def asset_xml(self) -> str:
        """``<asset>`` children the floor needs (the heightfield), or ''."""
        if self.rough_mm <= 0:
            return ""
        h = self.heights_mm()
        nrow, ncol = h.shape
        # MuJoCo's elevation rows run from +y to -y; ours (heights_mm) from -y to +y
        data = " ".join(repr(float(v)) for v in (h[::-1] / self.rough_mm).ravel())
        rx = (ROUGH_X_RANGE_MM[1] - ROUGH_X_RANGE_MM[0]) / 2 * MM
        ry = ROUGH_Y_HALF_MM * MM
        return (f'\n    <hfield name="terrain" nrow="{nrow}" ncol="{ncol}" '
                f'size="{rx!r} {ry!r} {self.rough_mm * MM!r} 0.05" elevation="{data}"/>')

    def floor_xml(self, friction: str) -> str:
        """The floor geom(s): a plane, or the heightfield (centred on its x range)."""
        if self.rough_mm <= 0:
            return (f'<geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="1" condim="3"\n'
                    f'          friction="{friction}" rgba="0.8 0.8 0.8 1"/>')
        cx = (ROUGH_X_RANGE_MM[0] + ROUGH_X_RANGE_MM[1]) / 2 * MM
        return (f'<geom name="floor" type="hfield" hfield="terrain" pos="{cx!r} 0 0" contype="1" conaffinity="1"\n'
                f'          condim="3" friction="{friction}" rgba="0.8 0.8 0.8 1"/>')


FLAT = Terrain()


def _number(part: str, text: str, lo: float, hi: float, lo_open: bool = False) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(f"terrain part {part!r}: {text!r} is not a number") from None
    if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ParameterError(f"terrain part {part!r}: value must be in {rng}, got {text}")
    return v


def parse_terrain(spec: str) -> Terrain:
    """Parse a terrain spec (see the module docstring); raises :class:`ParameterError` naming what is allowed."""
    allowed = "allowed: flat, slope:DEG, rough:MM[:SEED], mu:F, comma-separated (e.g. rough:8,mu:0.6)"
    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError(f"empty terrain spec ({allowed})")
    slope, rough, seed, mu = 0.0, 0.0, ROUGH_DEFAULT_SEED, None
    seen: set[str] = set()
    for part in (p.strip() for p in spec.split(",")):
        name, _, rest = part.partition(":")
        name = name.lower()
        if name in seen:
            raise ParameterError(f"terrain spec {spec!r} names {name!r} twice ({allowed})")
        seen.add(name)
        if name == "flat" and not rest:
            continue
        if name == "slope" and rest:
            slope = _number(part, rest, -MAX_SLOPE_DEG, MAX_SLOPE_DEG)
        elif name == "rough" and rest:
            amp, _, s = rest.partition(":")
            rough = _number(part, amp, 0.0, MAX_ROUGH_MM, lo_open=True)
            if s:
                if not s.isdigit() or int(s) > 2**32 - 1:
                    raise ParameterError(f"terrain part {part!r}: seed must be an integer 0 .. 4294967295")
                seed = int(s)
        elif name == "mu" and rest:
            mu = _number(part, rest, 0.0, MAX_MU, lo_open=True)
        else:
            raise ParameterError(f"unknown terrain part {part!r} ({allowed})")
    return Terrain(spec.strip(), slope, rough, seed, mu)
