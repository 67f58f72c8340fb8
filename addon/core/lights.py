"""From regions to lights: direction, irradiance and size of each region's light.

A region's light sits at the energy-weighted mean of its pixel directions; its rgb is the
region's summed radiance times solid angle, which is exactly the irradiance a point-like
(hard) Blender sun must have to deliver the same light to a surface facing it.

A sun with an angle keeps its irradiance at normal incidence at its Strength S, whatever the
angle (measured in Cycles and EEVEE, 0 to 150 degrees): it is a cone of half-angle a with the
uniform radiance S / (pi sin^2 a), so it sends S * 2 / (1 + cos a) in all, up to 1.6 times S at
150 degrees (a = 75 degrees). A soft sun therefore gets S = rgb times its cone's mean cosine (1 + cos a) / 2
(sun_strength): its light summed over directions is then the region's, as a hard sun's is, and
the surfaces around it get the region's energy, not more.

Two sizes are kept for a sun's angle (its angular diameter, which sets how soft its shadows
are): ``angle``, the cone of the region's solid angle, and ``spread_angle``, the cone over
which the region's energy is actually spread. The latter is the uniform cone with the same
energy-weighted mean cosine to the light's direction: for a cone of half-angle a the mean
cosine is (1 + cos a) / 2, and the region's mean cosine is |sum E w| / sum E (the length of
the mean direction), so a = acos(2 |sum E w| / sum E - 1). A point of light gives 0, light
spread evenly over a cap gives that cap, and 1 - cos being theta^2 / 2 to second order, this is
the cone of the same energy-weighted angular variance.

All sums are float64. Because lat-long pixel directions separate into a row factor and a
column factor, one sweep over the image gives every region's moments: the rows are taken
in chunks that one set of regions crosses, each chunk is converted to float64 once (while
it is in cache), column factors are applied per region with a matrix product and the
row factors after it.
"""

from dataclasses import dataclass

import numpy as np

from .color import REC709_LUMA, luminance
from .parallel import in_threads
from .probe import ProbeError
from .sphere import (column_azimuths, cone_angle, cone_mean_cosine, mean_cosine_cone_angle, pixel_direction,
                     row_polar_angles, row_solid_angles)

CHUNK_PIXELS = 1 << 16  # pixels converted to float64 per step: their 1.5 MB stay in cache
SMALLEST_NORMAL = float(np.finfo(np.float64).tiny)  # below it a double keeps fewer than its 53 bits


@dataclass(frozen=True)
class Light:
    direction: tuple  # unit vector toward the light, Blender world space
    rgb: tuple  # irradiance W/m^2 per channel
    strength: float  # luminance of rgb: the sun's Strength
    color: tuple  # rgb / strength (white for a black region)
    solid_angle: float  # steradians covered by the region
    angle: float  # angular diameter of a cone of that solid angle, radians
    region: tuple  # (x0, y0, x1, y1) half-open, y from the top row
    centroid_px: tuple  # energy centroid (x, y) in pixel units, y from the top
    spread_angle: float  # angular diameter of the cone the region's energy is spread over, radians


@dataclass(frozen=True)
class SunAngleRule:
    """How wide a sun is, and so how soft its shadows, as every interface names and shows it."""
    label: str
    description: str


SUN_ANGLE_RULES = {
    "hard": SunAngleRule("Hard", "Every sun has angle 0: sharp shadows, as in Debevec's paper"),
    "region": SunAngleRule("Region Size", "Every sun's angle is the angular diameter of the part of the sky it "
                                          "stands for (times Angle Scale): softer shadows"),
    "spread": SunAngleRule("Energy Spread", "Every sun's angle is the cone its part of the sky's light is spread "
                                            "over (the cone of the same energy-weighted mean cosine, times Angle "
                                            "Scale): soft where the light is diffuse, sharp where it comes from a "
                                            "small bright source"),
}
MAX_SUN_ANGLE = np.pi  # Blender's limit for a sun's angle


def sun_angle(light, rule, scale=1.0):
    """The angle a sun standing for ``light`` gets: 0 (``hard``, Debevec's point lights), its
    region's cone (``region``) or its energy's spread (``spread``), times ``scale``, at most pi."""
    if rule not in SUN_ANGLE_RULES:
        raise ValueError(f"sun angle rule must be one of {tuple(SUN_ANGLE_RULES)}, got {rule!r}")
    size = {"hard": 0.0, "region": light.angle, "spread": light.spread_angle}[rule]
    return float(min(size * scale, MAX_SUN_ANGLE))


def sun_strength(light_strength, angle):
    """The Strength of a Blender (or UsdLux, normalized) sun of full ``angle`` whose light summed
    over its cone is ``light_strength`` (a Light's strength or one rgb channel): times the cone's
    mean cosine, since such a sun keeps its Strength as the irradiance at normal incidence."""
    return float(light_strength * cone_mean_cosine(angle))


@dataclass(frozen=True)
class LightSet:
    lights: list
    width: int
    height: int
    method: str
    strength_scale: float
    rotation_euler_deg: tuple
    horizon_split: bool = False  # whether the horizon was cut first (horizon.py)

    @property
    def total_rgb(self):
        return tuple(float(c) for c in np.sum([light.rgb for light in self.lights], axis=0))


def region_lights(radiance, regions, lookup_matrix=None, strength_scale=1.0, irradiance_cells=None):
    """One Light per region of a tiling. ``lookup_matrix`` M maps world directions to image
    directions (a Mapping node's rotation), so a light's world direction is M^-1 (image direction).
    ``irradiance_cells`` (irradiance.CoarseCells), when given, also gets the image's luminance.
    ProbeError where ``strength_scale`` takes the lights' rgb beyond what doubles hold."""
    height, width = radiance.shape[:2]
    moments = region_moments(radiance, regions, irradiance_cells)
    scaled_rgb = scaled_light_rgb([moment.rgb for moment in moments], strength_scale)
    to_world = np.linalg.inv(lookup_matrix) if lookup_matrix is not None else np.eye(3)
    solid_angle_rows = np.concatenate([[0.0], np.cumsum(row_solid_angles(height, width))])
    lights = []
    for (x0, y0, x1, y1), moment, rgb in zip(regions, moments, scaled_rgb):
        if moment.energy > 0.0:
            length = np.linalg.norm(moment.direction_sum)
            image_direction = moment.direction_sum / length
            centroid = tuple(moment.centroid_sum / moment.energy)
            spread = float(mean_cosine_cone_angle(length / moment.energy))
        else:
            centroid = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
            image_direction = pixel_direction(*centroid, width, height)
            spread = 0.0
        solid_angle = float((solid_angle_rows[y1] - solid_angle_rows[y0]) * (x1 - x0))
        lights.append(make_light(to_world @ image_direction, rgb, solid_angle, (x0, y0, x1, y1), centroid, spread))
    return lights


def make_light(world_direction, rgb, solid_angle, region, centroid, spread_angle):
    """The Light of (scaled) ``rgb`` shining from ``world_direction`` (normalised here), standing for
    the pixels of ``region`` (``solid_angle`` steradians) whose energy centroid is ``centroid``."""
    direction = world_direction / np.linalg.norm(world_direction)
    strength = float(luminance(rgb))
    color = rgb / strength if strength > 0.0 else np.ones(3)
    return Light(direction=_floats(direction), rgb=_floats(rgb), strength=strength, color=_floats(color),
                 solid_angle=solid_angle, angle=float(cone_angle(solid_angle)), region=tuple(int(v) for v in region),
                 centroid_px=_floats(centroid), spread_angle=float(spread_angle))


def scaled_light_rgb(rgbs, strength_scale):
    """Each light's rgb (float64 arrays) times ``strength_scale``; ProbeError (one line) where a light's
    rgb, or their total, would overflow to infinity, or a lit one's fall below the smallest normal
    double, where it keeps only a few digits (or none)."""
    with np.errstate(over="ignore", under="ignore"):
        scaled = [strength_scale * rgb for rgb in rgbs]
        total = np.sum(scaled, axis=0)
    if not (np.all(np.isfinite(scaled)) and np.all(np.isfinite(total))):
        raise ProbeError(f"strength {float(strength_scale)!r} makes the lights' irradiance overflow to infinity; "
                         "use a smaller strength")
    if any(rgb.max() > 0.0 and scaled_rgb.max() < SMALLEST_NORMAL for rgb, scaled_rgb in zip(rgbs, scaled)):
        raise ProbeError(f"strength {float(strength_scale)!r} makes the lights' irradiance underflow below "
                         f"{SMALLEST_NORMAL:.3g}, where numbers lose their digits; use a larger strength")
    return scaled


@dataclass(frozen=True)
class RegionMoment:
    rgb: np.ndarray  # sum of radiance x solid angle
    energy: float  # sum of luminance x solid angle
    direction_sum: np.ndarray  # energy-weighted sum of pixel directions
    centroid_sum: np.ndarray  # energy-weighted sum of pixel centre coordinates (x, y)


def region_moments(radiance, regions, irradiance_cells=None):
    """RegionMoment of every region of a tiling of the image, in one threaded sweep; each
    chunk's float64 luminance also goes to ``irradiance_cells`` when given."""
    height, width = radiance.shape[:2]
    bounds = np.asarray(regions, dtype=np.int64).reshape(-1, 4)
    azimuth = column_azimuths(width)
    column_factors = np.stack([np.ones(width), np.cos(azimuth), np.sin(azimuth), np.arange(width) + 0.5], axis=1)
    theta = row_polar_angles(height)
    solid_angle = row_solid_angles(height, width)
    row_weights = np.stack([solid_angle, solid_angle * np.sin(theta), solid_angle * np.cos(theta),
                            solid_angle * (np.arange(height) + 0.5)])
    luma = np.asarray(REC709_LUMA)

    def span_sums(task):
        start, stop, members = task
        block = radiance[start:stop].astype(np.float64)
        block_luminance = block @ luma
        if irradiance_cells is not None:
            irradiance_cells.add(start, block_luminance)
        weights = row_weights[:, start:stop]
        results = []
        for member in members:
            x0, x1 = bounds[member, 0], bounds[member, 2]
            rgb = weights[0] @ (column_factors[x0:x1, 0] @ block[:, x0:x1])
            luminance_moments = weights @ (block_luminance[:, x0:x1] @ column_factors[x0:x1])
            results.append((rgb, luminance_moments))
        return members, results

    rgb_totals = np.zeros((len(bounds), 3))
    luminance_totals = np.zeros((len(bounds), 4, 4))
    for members, results in in_threads(span_sums, _row_span_tasks(bounds, width)):
        for member, (rgb, luminance_moments) in zip(members, results):
            rgb_totals[member] += rgb
            luminance_totals[member] += luminance_moments
    # rows of luminance_totals: row weights (1, sin, cos, y) x columns (1, cos, sin, x)
    return [RegionMoment(rgb=rgb, energy=float(m[0, 0]), direction_sum=np.array([m[1, 1], m[1, 2], m[2, 0]]),
                         centroid_sum=np.array([m[0, 3], m[3, 0]]))
            for rgb, m in zip(rgb_totals, luminance_totals)]


def _row_span_tasks(bounds, width):
    """(start, stop, region indices) for row chunks that one set of regions crosses."""
    y0, y1 = bounds[:, 1], bounds[:, 3]
    breaks = np.unique(np.concatenate([y0, y1]))
    rows_per_chunk = max(1, CHUNK_PIXELS // width)
    tasks = []
    for span_start, span_stop in zip(breaks[:-1], breaks[1:]):
        crossing = np.flatnonzero((y0 <= span_start) & (y1 > span_start))
        members = crossing.tolist()
        for start in range(int(span_start), int(span_stop), rows_per_chunk):
            tasks.append((start, min(start + rows_per_chunk, int(span_stop)), members))
    return tasks


def _floats(values):
    return tuple(float(v) for v in values)
