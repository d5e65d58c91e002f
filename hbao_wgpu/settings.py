"""HBAO settings: every field documents its unit, range, default and why.

`Settings` is what a user chooses.  The GPU constants (uniform block) are
filled from it and the camera in exactly one place, `gpu_constants()` in
`hbao_wgpu/params.py`; the NumPy twin reads the same `Settings`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from . import checks
from .noise import NOISE_KINDS  # the kinds noise.py can generate

ESTIMATORS = ("hbao", "gtao")
BLUR_KINDS = ("none", "gaussian", "gaussian_wide", "bilateral")
DEPTH_ENCODINGS = ("ogl", "linear")
RADIUS_UNITS = ("view", "scene")
RESOLUTIONS = ("full", "half", "quarter")
#: AO resolution -> factor f: the AO is marched on one texel of every f x f block.
RESOLUTION_FACTOR = {"full": 1, "half": 2, "quarter": 4}
#: Settings.resolution = 'auto' marches at half resolution from this shorter image side
#: up (full below): tests/cpu/test_settings_camera.py::test_auto_resolution_follows_the_image_size.
AUTO_HALF_MIN_SIDE = 256
LAYER_CHOICES = ("auto",)  # Settings.layers besides the counts 1 and 2


def _f(default, unit, lo, hi, doc, kind="num"):
    return field(default=default, metadata=dict(unit=unit, lo=lo, hi=hi, doc=doc, kind=kind))


@dataclass(frozen=True)
class Settings:
    # ---- sampling ------------------------------------------------------
    directions: int = _f(
        8,
        "count",
        4,
        64,
        "Sampling directions per pixel, a multiple of 4 (groups of 4 orthogonal "
        "directions, as in the HBAO report). 8 balances noise and cost; 12 is the HBAO report's default.",
        "int4",
    )
    steps: int = _f(
        6,
        "count",
        1,
        64,
        "Samples marched along each direction (fewer when the radius projects to fewer "
        "pixels). 6 is the HBAO report's default.",
        "int",
    )
    radius: float = _f(
        0.5,
        "view-space units",
        1e-9,
        1e12,
        "AO radius R: occluders farther than R do not count. In view-space units, or a fraction "
        "of the scene's size with radius_unit='scene'. 0.5 suits objects of about unit size.",
    )
    radius_unit: str = _f(
        "view",
        "choice",
        RADIUS_UNITS,
        None,
        "'view': radius in view-space (world) units; 'scene': radius as a fraction of the bounding "
        "radius of what is drawn (half the diagonal of the mesh's bounding box; the CLI and the batch use "
        "the framed box, without a large flat ground), so one setting suits "
        "meshes in any units. The absolute radius a render used is AOResult.radius.",
        "choice",
    )
    max_radius_px: float = _f(
        64.0,
        "pixels",
        1.0,
        4096.0,
        "Clamp of the radius projected on screen; bounds cost and cache misses for "
        "pixels near the camera (later HBAO versions clamp at about 50 px).",
    )
    resolution: str = _f(
        "auto",
        "choice",
        RESOLUTIONS + ("auto",),
        None,
        "Resolution the AO is marched at: 'half' and 'quarter' march one texel of every 2x2 or 4x4 "
        "block (a downsampled view z: 4x and 16x fewer pixels), blur there, and upsample to full "
        "resolution with depth- and normal-aware weights, so edges do not bleed. 'auto' (the "
        f"default): 'half' for images at least {AUTO_HALF_MIN_SIDE} px on their shorter side, "
        "'full' below, where half resolution starts to lose the AO's detail (measured on the "
        "accuracy scenes at the defaults: +0.0008 mean abs error at 256 px, +0.004 at 128, +0.010 at "
        "64, for a third of the time; README, Accuracy and cost), or as ao_min_side sets it. "
        "AOResult.resolution says which ran.",
        "choice",
    )
    ao_min_side: int = _f(
        0,
        "AO texels",
        0,
        4096,
        "With resolution 'auto': march at the coarsest of quarter, half and full resolution that keeps at "
        "least this many AO texels on the image's shorter side (full where none does), so the AO keeps "
        "the same detail whatever the image size; the presets set it (docs/accuracy-corpus.md). 0 (the "
        "default): the defaults' rule, half from AUTO_HALF_MIN_SIDE px.",
        "int",
    )
    ao_coarsest: str = _f(
        "quarter",
        "choice",
        RESOLUTIONS,
        None,
        "With resolution 'auto': the coarsest resolution it may pick ('full': always full). The ultra "
        "preset sets 'half', so that from 1024 px on the shorter side it marches as high does, where "
        "full resolution bought under 5 per cent on the corpus (docs/accuracy-corpus.md), and never coarser.",
        "choice",
    )
    bias_deg: float = _f(
        30.0,
        "degrees",
        0.0,
        89.0,
        "Tangent angle bias: hides false occlusion from coarse tessellation at the cost "
        "of some true occlusion. 30 is the HBAO report's default; use 0 to measure accuracy.",
    )
    strength: float = _f(1.0, "factor", 0.0, 10.0, "Contrast multiplier of the occlusion (1 = the physical estimate).")
    # ---- effects (each may be switched off, and then compiled out) ------
    attenuation: bool = _f(
        True,
        "switch",
        None,
        None,
        "Per-sample attenuation W(r) = 1 - r^2/R^2, so AO fades out smoothly at the radius.",
        "bool",
    )
    rotate: bool = _f(
        True,
        "switch",
        None,
        None,
        "Rotate the direction set per pixel by a noise angle in [0, 90deg / groups).",
        "bool",
    )
    jitter: bool = _f(
        True,
        "switch",
        None,
        None,
        "Offset the first step per pixel by a noise fraction in [0.1, 1.0] of a step.",
        "bool",
    )
    snap: bool = _f(
        True,
        "switch",
        None,
        None,
        "Snap every sample to its texel centre and unproject it, so the depth read belongs to the position used.",
        "bool",
    )
    noise: str = _f(
        "blue",
        "choice",
        NOISE_KINDS,
        None,
        "Per-pixel randomness: a tiled 64x64 void-and-cluster blue-noise texture (least "
        "visible structure), white noise, or none.",
        "choice",
    )
    noise_seed: int = _f(0, "integer", 0, 2**31 - 1, "Seed of the noise texture.", "int")
    estimator: str = _f(
        "hbao",
        "choice",
        ESTIMATORS,
        None,
        "'hbao': the original's uniform (solid-angle) estimator; 'gtao': cosine-weighted "
        "integration of the same horizons (Jimenez et al. 2016).",
        "choice",
    )
    # ---- depth layers ------------------------------------------------------
    layers: int | str = _f(
        1,
        "count",
        1,
        2,
        "Depth layers the march sees: 1, the visible surface only; 2 adds a second, depth-peeled "
        "layer (the nearest surface at least layer_separation behind the first, as in Mara et al., "
        "'Fast Global Illumination Approximations on Deep G-Buffers', HPG 2016), so occluders hidden "
        "behind the visible surface count too. Needs a mesh (Renderer.render) or depth2 (ao_from_gbuffer). "
        "Below full resolution the peel runs at the AO resolution, at the pixels layer 1 is taken from "
        "(a given depth2 is downsampled through the same texel as layer 1). 'auto': peel, "
        "measure the share of AO texels that layer 2 darkens (a 4 x 4-sample probe march over a quarter "
        "of them) and march 2 layers only where it reaches params.LAYER_PROBE_SHARE; AOResult.layers "
        "records the choice.",
        "layers",
    )
    layer_separation: float = _f(
        0.5,
        "AO radius",
        0.0,
        100.0,
        "Layers=2 only: the second layer starts this fraction of the AO radius R behind the first. "
        "0.5 R skips the back faces of objects thinner than R/2, whose inside a layer-1 horizon already "
        "counts as occluded, while surfaces farther back, which can hold an occluder within R, are kept.",
    )
    depth_mips: bool = _f(
        False,
        "switch",
        None,
        None,
        "Cache-aware sampling (as XeGTAO does): march samples 2^(l+3) AO texels or more from the "
        "pixel read view z from level l of a MIP chain (one fixed texel of each 2x2 block, so every "
        "value is a real surface point, and the sample sits at that texel), up to level 4. Off by "
        "default: on lavapipe it costs time at every preset and hardly changes the error "
        "(docs/performance.md, cache-aware sampling); on a GPU the coarser levels keep far taps in "
        "cache (not measured yet).",
        "bool",
    )
    # ---- blur ------------------------------------------------------------
    blur: str = _f(
        "gaussian",
        "choice",
        BLUR_KINDS,
        None,
        "'gaussian': k passes of the HBAO report's 5-tap kernel, taken as the one binomial kernel "
        "of 4k + 1 taps they make (x, then y); 'gaussian_wide': the sampled Gaussian of the same "
        "sigma = sqrt(k); 'bilateral': the sampled Gaussian with depth-aware cross-bilateral weights; 'none'.",
        "choice",
    )
    blur_passes: int = _f(
        2,
        "count",
        0,
        64,
        "k: the blur's variance in pixels^2 (sigma = sqrt(k)), what k passes of the 5-tap kernel "
        "(variance 1 each) give; every kind runs as one kernel per axis (cut at 3 sigma from k = 4). "
        "0 disables the blur.",
        "int",
    )
    blur_sharpness: float = _f(
        8.0,
        "1 / AO radius",
        0.0,
        1e4,
        "Bilateral only: weight falls as exp(-(dz * sharpness / R)^2) with dz the view-depth "
        "difference, so the edge-stopping scales with the scene like the radius does.",
    )
    # ---- G-buffer ----------------------------------------------------------
    depth_encoding: str = _f(
        "ogl",
        "choice",
        DEPTH_ENCODINGS,
        None,
        "'ogl': the HBAO report's (z_clip / w) * 0.5 + 0.5 with the OpenGL matrix (loses precision "
        "far away in float32); 'linear': view depth -z, bounded relative error.",
        "choice",
    )
    # ---- guard band ----------------------------------------------------------
    guard_band: float = _f(
        0.0,
        "projected AO radius",
        0.0,
        4.0,
        "A margin beyond every side of the image, as a multiple of the projected AO radius: the "
        "G-buffer (both layers) and the AO passes cover it too, so occluders just outside the frame "
        "count, and the AO is returned for the image itself. The radius is R * proj_scale / z at the "
        "nearest point of the mesh's bounds that the image sees (orthographic: R / pixel size), clamped "
        "to max_radius_px and the image's larger side; the margin is rounded up to a multiple of the "
        "resolution factor. Costs about (1 + 2 margin / side)^2. Renderer.render only (a given "
        "G-buffer or texture holds nothing beyond the image). 0: off.",
    )

    def __post_init__(self):
        # Wrong types raise TypeError, bad values ValueError; NumPy scalars are accepted
        # and stored as Python values (tests/cpu/test_settings.py).
        for f in fields(self):
            v, m, what = getattr(self, f.name), f.metadata, f"settings.{f.name}"
            kind = m["kind"]
            if kind == "bool":
                v = checks.boolean(what, v)
            elif kind == "choice":
                v = checks.choice(what, v, m["lo"])
            elif kind == "layers":
                v = checks.count_or_choice(what, v, m["lo"], m["hi"], LAYER_CHOICES)
            elif kind in ("int", "int4"):
                v = checks.integer(what, v, m["lo"], m["hi"])
                if kind == "int4" and v % 4:
                    raise ValueError(f"{what} must be a multiple of 4 in [{m['lo']}, {m['hi']}], got {v!r}")
            else:
                v = checks.number(what, v, m["lo"], m["hi"], m["unit"])
            object.__setattr__(self, f.name, v)

    def for_scene(self, bounding_radius: float) -> Settings:
        """These settings with the radius in view-space units: a 'scene' radius is scaled
        by the bounding radius of what is drawn; a 'view' radius stays as it is."""
        if self.radius_unit == "view":
            return self
        r = self.radius * float(bounding_radius)
        lo, hi = SETTINGS_RANGE["radius"]
        if not lo <= r <= hi:
            raise ValueError(
                f"settings.radius {self.radius:g} x the scene's bounding radius {bounding_radius:g} = {r:g} "
                f"view units, outside [{lo:g}, {hi:g}]"
            )
        return replace(self, radius=r, radius_unit="view")

    def for_size(self, width: int, height: int) -> Settings:
        """These settings with resolution 'auto' resolved for a width x height image (the
        image itself, without a guard band): with ao_min_side 0, 'half' from
        AUTO_HALF_MIN_SIDE on the shorter side, else 'full'; otherwise the coarsest
        resolution whose AO grid keeps ao_min_side texels on the shorter side, else
        'full'; either no coarser than ao_coarsest.  A set resolution stays as it is."""
        if self.resolution != "auto":
            return self
        side = min(width, height)
        allowed = RESOLUTIONS[: RESOLUTIONS.index(self.ao_coarsest) + 1]  # full .. ao_coarsest
        if self.ao_min_side == 0:
            return replace(self, resolution="half" if side >= AUTO_HALF_MIN_SIDE and "half" in allowed else "full")
        fits = (n for n in ("quarter", "half") if n in allowed and side >= RESOLUTION_FACTOR[n] * self.ao_min_side)
        return replace(self, resolution=next(fits, "full"))

    @staticmethod
    def coerce(settings) -> Settings:
        """`settings` itself, or the defaults for None; anything else is a TypeError."""
        if settings is None:
            return Settings()
        if not isinstance(settings, Settings):
            raise TypeError(
                f"settings must be a hbao_wgpu.Settings (or None for the defaults), got "
                f"{type(settings).__name__}; e.g. Settings(radius=1.0) or Settings.preset('high')"
            )
        return settings

    def replace(self, **kw) -> Settings:
        return replace(self, **kw)

    @property
    def blur_enabled(self) -> bool:
        return self.blur != "none" and self.blur_passes > 0

    @staticmethod
    def preset(name: str, **overrides) -> Settings:
        """A quality preset ('low', 'medium', 'high', 'ultra'; 'custom' = the
        defaults), any case, with `overrides` applied on top.  The presets are
        points of the measured accuracy-vs-time Pareto front (README, "Accuracy
        and cost"); they set sampling, resolution, layers, guard band and blur
        only, so radius etc. stay yours."""
        key = str(name).lower()
        if key not in PRESETS:
            raise ValueError(f"preset must be one of {list(PRESETS)}, got {name!r}")
        unknown = sorted(set(overrides) - {f.name for f in fields(Settings)})
        if unknown:
            raise ValueError(
                f"unknown setting(s) {unknown} for preset {name!r}; settings are: {[f.name for f in fields(Settings)]}"
            )
        return Settings(**{**PRESETS[key], **overrides})

    @staticmethod
    def table_markdown() -> str:
        """The settings table for the README (name, default, unit, range, meaning)."""
        rows = ["| setting | default | unit | range | what and why |", "| --- | --- | --- | --- | --- |"]
        for f in fields(Settings):
            m = f.metadata
            rng = (
                ", ".join(m["lo"])
                if m["kind"] == "choice"
                else ("on/off" if m["kind"] == "bool" else f"{m['lo']} .. {m['hi']}")
            )
            if m["kind"] == "layers":
                rng += ", " + ", ".join(LAYER_CHOICES)
            rows.append(f"| `{f.name}` | `{f.default!r}` | {m['unit']} | {rng} | {m['doc']} |")
        return "\n".join(rows)


#: Quality presets: Settings overrides chosen on the tuning part of the corpus of real
#: models (benchmarks/corpus_accuracy.py; docs/accuracy-corpus.md, README "Accuracy and
#: cost"), each step up more accurate on average than the one below at 256 x 256, 512 x
#: 512 and 1920 x 1080, with both estimators (at 1080p ultra buys least over high).  What
#: buys accuracy there is the AO texels on the
#: image's shorter side, the second layer and the guard band, not sampling beyond 16 x 16
#: nor the blur (it cost accuracy at every preset): low marches one layer, d8 s8, with at
#: least 256 AO texels on the shorter side (full resolution at 256 px, half at 512 px,
#: quarter at 1080p); medium d16 s16 with layers='auto' and at least 128 texels (half at
#: 256 px, quarter from 512 px); high at half and ultra at full resolution, both with a
#: guard band of a quarter of the projected radius (occluders just outside the frame).
#: From 1024 px on the shorter side ultra marches at half resolution (at least 512 AO
#: texels, never coarser than half), as high does: full resolution bought 1.4 % there
#: (HBAO, tuning part, 1080p), so the ladder is a step shorter at such sizes.
#: All lift max_radius_px to 256 (at 64 px the clamp cut R short on most pixels at 512 x
#: 512) and turn the blur off.  The test
#: tests/accuracy/test_accuracy.py::test_presets_are_what_the_committed_benchmark_measured
#: fails until the corpus benchmark is run again after a change here.
_PRESET_BASE = dict(bias_deg=0.0, max_radius_px=256.0, blur="none")
PRESETS: dict[str, dict] = {
    "low": dict(directions=8, steps=8, resolution="auto", ao_min_side=256, **_PRESET_BASE),
    "medium": dict(directions=16, steps=16, resolution="auto", ao_min_side=128, layers="auto", **_PRESET_BASE),
    "high": dict(directions=16, steps=16, resolution="half", layers="auto", guard_band=0.25, **_PRESET_BASE),
    "ultra": dict(
        directions=16,
        steps=16,
        resolution="auto",
        ao_min_side=512,
        ao_coarsest="half",
        layers="auto",
        guard_band=0.25,
        **_PRESET_BASE,
    ),
    "custom": dict(),
}


def _count_or_word(text: str) -> int | str:
    """A command-line value of Settings.layers: an integer, or a word ('auto') as given."""
    return int(text) if text.strip().lstrip("-").isdigit() else text


def fields_for_cli():
    """(name, python type, help) of every setting, for argparse."""
    out = []
    for f in fields(Settings):
        m = f.metadata
        typ = {"bool": bool, "int": int, "int4": int, "choice": str, "layers": _count_or_word}.get(m["kind"], float)
        rng = "|".join(m["lo"]) if m["kind"] == "choice" else ("" if typ is bool else f"{m['lo']}..{m['hi']}")
        out.append((f.name, typ, f"{m['doc']} [{m['unit']}; {rng}; default {f.default!r}]"))
    return out


#: The accepted (lo, hi) of every numeric setting.
SETTINGS_RANGE = {
    f.name: (f.metadata["lo"], f.metadata["hi"])
    for f in fields(Settings)
    if f.metadata["kind"] in ("num", "int", "int4")
}
