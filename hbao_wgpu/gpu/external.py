"""AO on wgpu textures of the caller's device, with no read-back: `Renderer.encode_ao`.

The rules (tests/gpu/test_texture_api.py guards each):
* depth: a depth32float texture (depth_kind 'webgpu': d = clip z / clip w in [0, 1]
  of `projection`, as a WebGPU renderer writes its depth buffer, forward or reversed
  Z; background is the far plane's depth, 1 forward, 0 reversed) or an r32float one
  (depth_kind 'linear': view distance -z, background where it is not > 0 and finite);
  usage TEXTURE_BINDING.
* projection: a (4, 4) WebGPU matrix (clip z in [0, w], row-major maths layout
  clip = M @ [x, y, z, 1]; pygfx's camera.projection_matrix) — perspective, centred or
  off-centre, finite or infinite far, forward or reversed Z, or orthographic (near may
  be <= 0: the view z is then shifted along -z, which changes no orthographic AO) — or
  a hbao_wgpu Projection / Camera (an OpenGL frustum: the depth is then its forward
  [0, 1] depth, which is the 'ogl' encoding).  View space is OpenGL's (right-handed,
  looking down -z), as pygfx's is.
* normals (optional): rgba16float or rgba32float view-space normals (xyz), usage
  TEXTURE_BINDING; gbuffer.py's rules (zero = background, normalised, flipped to face
  the camera).  None: derived from the depth by the normals pass.
* depth2 (Settings.layers = 2 only, and then required): the second depth layer, the
  nearest surface behind the visible one per pixel, a texture of depth's format, kind
  and size (background: as for depth).  Only its depth is read (the march takes layer
  2's view z).  A texel where depth is background, or that lies less than
  layer_separation x R behind depth's surface, is dropped on the GPU (read as nothing
  behind: the depth peel's rule, wgsl/import_depth.wgsl LAYER2), as no CPU check of a
  texture is possible without a read-back.
* out: r32float, rgba16float or rgba8unorm, usage STORAGE_BINDING, the depth's size;
  a texture of one mip level, or a view of one level (a storage binding writes one).
* mip levels: a texture is measured at level 0, a view at its own base level (a view
  of level 1 of a 128x96 texture is 64x48).  wgpu's views do not say which levels
  they show, so create_view is wrapped to note them (`_note_view_levels`); a view of
  a texture of several levels made before hbao_wgpu.gpu was imported is refused.
* settings: a radius in view units (radius_unit 'scene' needs the depth on the CPU).
Textures or their default views are accepted; all are checked before anything is
encoded, and a bad one is a TypeError / ValueError naming what is wrong and allowed.
"""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
import wgpu

from .. import checks
from ..camera import MAX_FAR_OVER_NEAR, Camera, Projection
from ..gbuffer import as_projection, check_layers
from ..params import layer_separation
from ..settings import Settings
from .passes import ExportPass

TU = wgpu.TextureUsage
DEPTH_FORMATS = {"webgpu": ("depth32float",), "linear": ("r32float",)}
NORMAL_FORMATS = ("rgba16float", "rgba32float")
OUT_FORMATS = ExportPass.FORMATS  # storage-writable in core WebGPU
KIND_CODE = {"webgpu": 0, "linear": 1}


@dataclass
class TextureInput:
    """What the import and export passes read of one encode_ao call (Frame.external)."""

    kind_code: int
    depth: object  # texture views
    normals: object
    out: Any
    decode: object  # the import pass's Decode uniform (k0, k1, far_d, sign, min_separation)
    depth2: object = None  # the second depth layer's view (Settings.layers = 2)

    @property
    def format(self) -> str:
        """The out texture's format (the export pass that writes it)."""
        return self.out.texture.format


@dataclass(frozen=True)
class Decode:
    """The import pass's depth decode (wgsl/import_depth.wgsl): z = -k1 / ((d - far_d) + k0)
    perspective, ((d - far_d) + k0) / k1 orthographic; sign +1 forward Z, -1 reversed."""

    k0: float
    k1: float
    far_d: float
    sign: float

    def view_z(self, d, ortho: bool) -> np.ndarray:
        """The same decode in float64 (NaN for background), for tests and NumPy users."""
        e = np.asarray(d, np.float64) - self.far_d
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (e + self.k0) / self.k1 if ortho else -self.k1 / (e + self.k0)
        return np.where(self.sign * e < 0, z, np.nan)


def _distance(num: float, den: float) -> float:
    """num / den as a view distance: inf where den is 0 (the plane at infinity)."""
    return np.inf if den == 0.0 else num / den


def webgpu_decode(projection) -> tuple[Projection, Decode]:
    """The Projection the passes after the import read (its x and y rows) and the depth
    decode, from a WebGPU matrix or a hbao_wgpu Projection / Camera (module docstring)."""
    if isinstance(projection, (Projection, Camera)):
        m = as_projection(projection).matrix()
        m[2] = (m[2] + m[3]) / 2  # OpenGL z_ndc in [-1, 1] -> WebGPU depth (z_ndc + 1) / 2
    else:
        try:
            m = np.array(projection, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise TypeError(
                f"projection must be a (4, 4) matrix of numbers, got {type(projection).__name__}: {e}"
            ) from None
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"projection must be a (4, 4) matrix of finite numbers, got {np.round(m, 6).tolist()}")
    ortho = bool(np.all(np.abs(m[3] - (0, 0, 0, 1)) <= 1e-6))
    a, b = float(m[2, 2]), float(m[2, 3])
    # view distances D (z = -D) where the depth is 0 and 1: d = b/D - a perspective, b - a D ortho
    d0, d1 = (_distance(b, a), _distance(b - 1.0, a)) if ortho else (_distance(b, a), _distance(b, a + 1.0))
    near, far = min(d0, d1), max(d0, d1)
    if not (near < far and np.isfinite(near) and (ortho or near > 0.0)) or (ortho and not np.isfinite(far)):
        raise ValueError(
            "projection's depth row must map [near, far] onto [0, 1] (a WebGPU matrix, clip z in [0, w]); "
            f"this one maps depth 0 and 1 to view distances {d0!r} and {d1!r}"
        )
    far_d = 1.0 if d1 > d0 else 0.0
    if ortho:
        shift = 0.0 if near > 0.0 else 2.0 * near - far  # z' = z + shift: the visible range in z' < 0
        b2 = b - a * shift
        near, far = near - shift, far - shift
        dec = Decode(far_d - b2, a, far_d, 1.0 if far_d else -1.0)
    else:
        dec = Decode(a + far_d, b, far_d, 1.0 if far_d else -1.0)
        # only the x and y rows are read after the import pass (linearize_depth alone reads the z
        # row), so a far plane beyond what Projection holds (at infinity, say) is pulled in
        far = min(far, near * MAX_FAR_OVER_NEAR)
    gl = m.copy()
    gl[2, 2:] = (-2 / (far - near), -(far + near) / (far - near)) if ortho else (
        -(far + near) / (far - near), -2 * far * near / (far - near))  # fmt: skip
    return Projection.from_matrix(gl), dec


def _usage_names(flags: int) -> list[str]:
    return [name for name in ("COPY_SRC", "COPY_DST", "TEXTURE_BINDING", "STORAGE_BINDING", "RENDER_ATTACHMENT")
            if flags & getattr(TU, name)]  # fmt: skip


# The mip levels a texture view shows, (base level, level count), by view: wgpu-py's views
# do not say (GPUTextureView.size is the texture's, at level 0), so create_view is wrapped
# to note them (`_note_view_levels`); nothing else about it changes.
_VIEW_LEVELS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _note_view_levels() -> None:
    """Wrap the wgpu backend's GPUTexture.create_view (once) so that every view made
    after hbao_wgpu.gpu is imported records the mip levels it shows."""
    cls = _native_texture_class()
    if cls is None or getattr(cls.create_view, "_hbao_notes_levels", False):
        return
    original = cls.create_view

    @functools.wraps(original)
    def create_view(self, *args, **kw):
        view = original(self, *args, **kw)
        base = int(kw.get("base_mip_level", 0) or 0)
        count = kw.get("mip_level_count") or self.mip_level_count - base
        try:
            _VIEW_LEVELS[view] = (base, int(count))
        except TypeError:  # a view type without weak references: its levels stay unknown
            pass
        return view

    create_view._hbao_notes_levels = True  # type: ignore[attr-defined]
    cls.create_view = create_view


def _native_texture_class():
    try:
        from wgpu.backends.wgpu_native import GPUTexture
    except ImportError:  # pragma: no cover - another backend
        return None
    return GPUTexture


_note_view_levels()


def _levels(view, tex, what: str) -> tuple[int, int]:
    """(base level, level count) of a view of `tex`; a view whose levels were not noted
    is unambiguous only on a texture of one level."""
    levels = _VIEW_LEVELS.get(view)
    if levels is not None:
        return levels
    if tex.mip_level_count == 1:
        return 0, 1
    raise ValueError(
        f"{what}: hbao-wgpu cannot tell which mip level of the {tex.mip_level_count}-level texture this view "
        "shows (it was made before hbao_wgpu.gpu was imported); make the view after importing it, or pass "
        "a texture of one mip level"
    )


def _texture(device, what: str, tex, formats, usage: int, size=None):
    """(view, (width, height)) of a checked texture or texture view; a view is measured
    at its own base mip level ("got 128x96" for a valid 64x48 view of level 1 before), and
    `out`, a storage binding, must show exactly one level
    (tests/integration/test_reliability_26.py::test_encode_ao_mip_levels)."""
    if isinstance(tex, wgpu.GPUTextureView):
        view, tex = tex, tex.texture
        base, count = _levels(view, tex, what)
    elif isinstance(tex, wgpu.GPUTexture):
        base, count = 0, tex.mip_level_count
        if usage == TU.STORAGE_BINDING and count != 1:
            raise ValueError(
                f"{what} texture has {count} mip levels, and a storage binding writes one: pass a view of the level "
                f"to write, {what}.create_view(base_mip_level=LEVEL, mip_level_count=1), or a texture of one level"
            )
        view = tex.create_view(label=f"encode_ao {what}")
    else:
        raise TypeError(f"{what} must be a wgpu GPUTexture or GPUTextureView, got {type(tex).__name__}")
    if usage == TU.STORAGE_BINDING and count != 1:
        raise ValueError(
            f"{what} view shows {count} mip levels, and a storage binding writes one: make it with mip_level_count=1"
        )
    if getattr(tex, "_device", device) is not device:
        raise ValueError(f"{what} texture was made on another device than this Renderer's: Renderer(device=...)")
    if tex.format not in formats:
        raise ValueError(f"{what} texture must have format {' or '.join(formats)}, got {tex.format}")
    if tex.dimension != "2d" or tex.size[2] != 1 or tex.sample_count != 1:
        raise ValueError(
            f"{what} texture must be 2d, one layer, one sample; got {tex.dimension}, {tex.size[2]} layers, "
            f"{tex.sample_count} samples"
        )
    if not tex.usage & usage:
        has = " | ".join(_usage_names(tex.usage)) or "none"
        raise ValueError(
            f"{what} texture lacks the {_usage_names(usage)[0]} usage it needs (it has {has}): "
            f"create it with usage including wgpu.TextureUsage.{_usage_names(usage)[0]}"
        )
    w, h = max(1, tex.width >> base), max(1, tex.height >> base)  # the view's size, at its base level
    at = f" (mip level {base} of {tex.width}x{tex.height})" if base else ""
    if size is not None and (w, h) != size:
        raise ValueError(f"{what} texture must be the depth texture's size {size[0]}x{size[1]}, got {w}x{h}{at}")
    return view, (w, h)


def texture_settings(settings, has_layer2: bool) -> Settings:
    """The Settings encode_ao runs with ('auto' layers: 1 with one layer given), or a
    ValueError for settings it cannot run: layers=2 without depth2 (or depth2 with
    layers 1 or 'auto'), a guard band (nothing is drawn beyond the given image) or a
    'scene' radius (it needs the depth on the CPU).  Checked before anything is recorded;
    the pygfx pass checks its settings here when it is made, not at its first draw
    (tests/integration/test_reliability_26.py::test_pygfx_pass_refuses_settings_it_cannot_draw)."""
    settings = Settings.coerce(settings)
    check_layers(settings, False, has_layer2)
    if settings.layers == "auto" and has_layer2:
        raise ValueError(
            "encode_ao records without reading back, so it cannot run the layer probe of layers='auto' on "
            "depth2: use layers=2 (or layers=1 without depth2)"
        )
    if settings.layers == "auto":
        settings = settings.replace(layers=1)  # one layer given: nothing to probe (as ao_from_gbuffer)
    if settings.radius_unit != "view":
        raise ValueError(
            "encode_ao needs settings.radius_unit='view' (a radius in view-space units): a 'scene' radius "
            "is a fraction of the scene's size, which needs the depth on the CPU"
        )
    if settings.guard_band > 0:  # Renderer._begin's check_guard too; here before anything else
        raise ValueError(
            f"settings.guard_band={settings.guard_band:g} needs the mesh (Renderer.render / submit): a texture "
            "given to encode_ao has no data beyond the image; use guard_band=0 (the presets "
            "high and ultra set one: Settings.preset('high', guard_band=0))"
        )
    return settings


def encode_ao(
    r, encoder, depth, projection, out, normals=None, settings=None, depth_kind="webgpu", depth2=None
) -> list:
    """Renderer.encode_ao (see there and the module docstring); returns the dispatch names."""
    settings = texture_settings(settings, depth2 is not None)
    kind = checks.choice("depth_kind", depth_kind, tuple(DEPTH_FORMATS))
    if encoder is not None and not isinstance(encoder, wgpu.GPUCommandEncoder):
        raise TypeError(f"encoder must be a wgpu GPUCommandEncoder or None, got {type(encoder).__name__}")
    proj, dec = webgpu_decode(projection)
    d = r.device
    depth_view, size = _texture(d, "depth", depth, DEPTH_FORMATS[kind], TU.TEXTURE_BINDING)
    r.check_size(*size)
    settings = settings.for_size(*size)  # resolution 'auto'
    normals_view = (
        None if normals is None else _texture(d, "normals", normals, NORMAL_FORMATS, TU.TEXTURE_BINDING, size)[0]
    )
    depth2_view = (
        None if depth2 is None else _texture(d, "depth2", depth2, DEPTH_FORMATS[kind], TU.TEXTURE_BINDING, size)[0]
    )
    out_view, _ = _texture(d, "out", out, OUT_FORMATS, TU.STORAGE_BINDING, size)
    read = {v.texture for v in (depth_view, normals_view, depth2_view) if v is not None}
    if out_view.texture in read:
        raise ValueError(
            "out must be another texture than depth, normals and depth2 (the AO cannot overwrite its input)"
        )
    data = np.array([dec.k0, dec.k1, dec.far_d, dec.sign, layer_separation(settings)], np.float32)
    with r._lock:
        enc = encoder or d.create_command_encoder(label="hbao-wgpu encode_ao")
        buf = d.create_buffer_with_data(data=data, usage=wgpu.BufferUsage.UNIFORM, label="encode_ao decode")
        ext = TextureInput(KIND_CODE[kind], depth_view, normals_view, out_view, buf, depth2_view)
        frame = r._begin(enc, settings, proj, *size, derive_normals=normals is None, external=ext)
        r.graph.encode(enc, frame, r.pipelines, r.resources)  # the import pass, the AO passes and the export
        if encoder is None:
            d.queue.submit([enc.finish()])
    return frame.dispatches
