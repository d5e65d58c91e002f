"""HBAO for pygfx: an effect pass that runs hbao-wgpu on pygfx's own depth buffer.

    from hbao_wgpu.integrations.pygfx import HBAOPass
    renderer.effect_passes = [HBAOPass(camera, radius=0.5), *renderer.effect_passes]

`HBAOPass` is a pygfx `EffectPass` (USES_DEPTH): in its render() it records
hbao-wgpu's compute passes (`Renderer.encode_ao`, on pygfx's shared device) into the
command encoder pygfx hands it, reading pygfx's depth32float depth buffer with the
camera's projection_matrix (WebGPU convention, depth in [0, 1]; right-handed view
space looking down -z, as hbao-wgpu's), into an AO texture of its own; then draws
pygfx's full-screen quad with colour * AO into pygfx's target (wgsl/composite.wgsl).
Nothing is read back.  Put it before pygfx's anti-aliasing pass (the default list
holds one), so the AO is smoothed with the rest.

The camera is given to the pass: pygfx's effect passes receive the textures only.
The AO is of the whole image with that camera; a render with several viewports and
cameras in one flush gets the AO of the one camera.  Tests:
tests/integration/test_pygfx.py.
"""

from __future__ import annotations

from dataclasses import replace

try:
    import pygfx
    from pygfx.renderers.wgpu import EffectPass
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError(f"hbao_wgpu.integrations.pygfx needs pygfx: pip install 'hbao-wgpu[pygfx]' ({e})") from e
import wgpu

from ..gpu import Renderer
from ..gpu.external import texture_settings
from ..gpu.shaders import shader_source
from ..settings import Settings

_renderers: dict = {}  # device -> Renderer: one per device, shared by the passes on it


def renderer_for(device) -> Renderer:
    """The hbao-wgpu Renderer on `device` (pygfx's shared device), made once."""
    key = id(device)
    if key not in _renderers or _renderers[key].device is not device:
        _renderers[key] = Renderer(device=device)
    return _renderers[key]


class HBAOPass(EffectPass):
    """Ambient occlusion as a pygfx effect pass: colour * AO.

    camera: the pygfx camera the scene is rendered with (its projection_matrix is read
      at every render, so zoom, resizes and depth-range changes follow).
    settings: hbao_wgpu Settings (or a preset name, e.g. 'medium', taken with its guard band
      off: nothing lies beyond pygfx's depth buffer); keyword arguments
      (radius=0.5, strength=..., any Settings field) replace fields of it.  The radius
      is in world units (radius_unit 'view').
    """

    USES_DEPTH = True
    wgsl = shader_source("composite")

    def __init__(self, camera, settings=None, **fields):
        super().__init__()
        if not isinstance(camera, pygfx.Camera):
            raise TypeError(f"camera must be a pygfx Camera, got {type(camera).__name__}")
        base = Settings.preset(settings, guard_band=0.0) if isinstance(settings, str) else Settings.coerce(settings)
        self.camera, self.settings = camera, replace(base, **fields) if fields else base
        if self.settings.radius_unit != "view":
            raise ValueError("HBAOPass needs radius_unit='view': the radius in world units")
        # What encode_ao would refuse at every draw (pygfx logs a "Draw error" and shows a
        # black frame) is refused here (tests/integration/test_reliability_26.py).
        if self.settings.layers == 2:
            raise ValueError("HBAOPass cannot use layers=2: pygfx gives it one depth layer; use layers=1 (or 'auto')")
        if self.settings.guard_band > 0:
            raise ValueError(
                f"HBAOPass cannot use guard_band={self.settings.guard_band:g}: it sees pygfx's depth buffer "
                "only, with nothing beyond the image; use guard_band=0"
            )
        try:
            texture_settings(self.settings, has_layer2=False)
        except ValueError as e:
            raise ValueError(f"HBAOPass cannot draw with these settings: {e}") from None
        self._hbao = renderer_for(self._device)
        self._ao = self._ao_view = None

    def _ao_texture(self, size):
        if self._ao is None or tuple(self._ao.size[:2]) != tuple(size):
            usage = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.TEXTURE_BINDING
            self._ao = self._device.create_texture(size=(*size, 1), format="rgba16float", usage=usage, label="hbao")
            self._ao_view = self._ao.create_view()
        return self._ao_view

    def render(self, command_encoder, color_tex, depth_tex, target_tex):
        """pygfx's EffectPass.render: AO of depth_tex into our texture, then colour * AO."""
        ao = self._ao_texture(depth_tex.size[:2])
        proj = self.camera.projection_matrix
        self._hbao.encode_ao(command_encoder, depth_tex, proj, ao, settings=self.settings, depth_kind="webgpu")
        # FullQuadPass.render binds the named views (colorTex, aoTex) and draws into targetTex
        super(EffectPass, self).render(command_encoder, colorTex=color_tex, aoTex=ao, targetTex=target_tex)


__all__ = ["HBAOPass", "renderer_for"]
