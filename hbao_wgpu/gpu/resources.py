"""GPU resources that outlive a call: textures per image size, the staging pool for
read-back, kernel and noise buffers, bind groups.  Each cache is bounded (least
recently used entries are dropped; tests/gpu/test_resources.py checks every bound)
and every resource carries a label.
"""

from __future__ import annotations

from collections import OrderedDict
from functools import cached_property

import numpy as np
import wgpu

from ..noise import noise_texture
from ..params import DEPTH_MIP_LEVELS, WORKGROUP_SIZE, shift_noise

NOISE_SIZE = 64  # side of the tiled noise texture, texels

TU = wgpu.TextureUsage
BU = wgpu.BufferUsage


class LRU:
    """A dict of at most `size` entries; `get(key, make)` returns the entry, making it
    on a miss, and marks it most recently used.  Dropped entries are not destroyed (a
    queued submission may still use them); wgpu releases them when unreferenced."""

    def __init__(self, size: int):
        self.size = size
        self._d: OrderedDict = OrderedDict()

    def get(self, key, make):
        if key in self._d:
            self._d.move_to_end(key)
            return self._d[key]
        value = self._d[key] = make()
        while len(self._d) > self.size:
            self._d.popitem(last=False)
        return value

    def __len__(self):
        return len(self._d)

    def __contains__(self, key):
        return key in self._d

    def items(self):
        return self._d.items()


class Targets:
    """The textures of one image size and AO resolution factor f: G-buffer, depth and
    view z at full size; the view z and three AO buffers (HBAO output, two blur
    ping-pong buffers) at the AO resolution ceil(size / f); with f > 1 also the
    upsampled full-size AO.  Plus the bind groups made on them."""

    def __init__(self, device, width: int, height: int, factor: int = 1, pair_format: str = "rg32float"):
        size = (width, height, 1)
        self.width, self.height, self.factor = width, height, factor
        self.pair_format = pair_format  # Layer2.pair's format (PAIR_FORMATS)
        self.low_width, self.low_height = -(-width // factor), -(-height // factor)
        low = (self.low_width, self.low_height, 1)
        self.gbuffer = device.create_texture(
            size=size,
            format="rgba32float",
            label=f"gbuffer {width}x{height}",
            # STORAGE_BINDING: read as a read-only storage texture (Renderer(reads='storage'))
            usage=TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING | TU.STORAGE_BINDING | TU.COPY_SRC | TU.COPY_DST,
        )
        self.depth = device.create_texture(
            size=size, format="depth32float", usage=TU.RENDER_ATTACHMENT, label=f"zbuffer {width}x{height}"
        )
        usage = TU.STORAGE_BINDING | TU.TEXTURE_BINDING | TU.COPY_SRC
        r32 = lambda sz, name: device.create_texture(size=sz, format="r32float", usage=usage, label=name)
        lw, lh = self.low_width, self.low_height
        # view z: the G-buffer pass's second colour target, or written by a compute pass
        self.view_z = device.create_texture(
            size=size, format="r32float", usage=usage | TU.RENDER_ATTACHMENT, label=f"view_z {width}x{height}"
        )
        self.view_z_low = self.view_z if factor == 1 else r32(low, f"view_z 1/{factor} {lw}x{lh}")
        self.ao = [r32(low, f"ao{i} {lw}x{lh}") for i in range(3)]
        self.ao_full = None if factor == 1 else r32(size, f"ao upsampled {width}x{height}")
        self._views: dict = {}
        self.bind_groups = LRU(32)
        self._device = device
        self._layer2: Layer2 | None = None
        self._depth_mips: DepthMips | None = None

    @property
    def layer2(self) -> Layer2:
        """The second depth layer's textures (Settings.layers = 2), made on first use:
        with one layer they never exist (tests/gpu/test_layers.py checks it)."""
        if self._layer2 is None:
            self._layer2 = Layer2(self._device, self.width, self.height, self.factor, self.depth, self.pair_format)
        return self._layer2

    @property
    def depth_mips(self) -> DepthMips:
        """The view-z MIP chain at the AO resolution (Settings.depth_mips), made on first use."""
        if self._depth_mips is None:
            self._depth_mips = DepthMips(self._device, self.low_width, self.low_height)
        return self._depth_mips

    def _tile_list(self, name: str):
        """A tile list (wgsl/tile_list.wgsl): the indirect dispatch's arguments (16 bytes),
        then one u32 per tile of WORKGROUP_SIZE x WORKGROUP_SIZE AO texels."""
        n = -(-self.low_width // WORKGROUP_SIZE) * -(-self.low_height // WORKGROUP_SIZE)
        size = 16 + 16 * -(-n // 4)  # whole 16-byte rows: the shader's struct is 32 bytes at least
        usage = BU.STORAGE | BU.INDIRECT | BU.COPY_DST | BU.COPY_SRC  # COPY_SRC: tests read the list
        return self._device.create_buffer(size=size, usage=usage, label=f"{name} {self.low_width}x{self.low_height}")

    @cached_property
    def tiles(self):
        """The HBAO pass's tile list (wgsl/tiles.wgsl)."""
        return self._tile_list("hbao tiles")

    @cached_property
    def blur_tiles(self):
        """The blur's tile list (made with the HBAO pass's: wgsl/tiles.wgsl)."""
        return self._tile_list("blur tiles")

    @cached_property
    def upsample_tiles(self):
        """The upsample's tile list (wgsl/tiles_upsample.wgsl)."""
        return self._tile_list("upsample tiles")

    @property
    def has_layer2(self) -> bool:
        return self._layer2 is not None

    def view(self, tex):
        key = id(tex)
        if key not in self._views:
            self._views[key] = tex.create_view(label=tex.label)
        return self._views[key]


class DepthMips:
    """The AO resolution's view z (level 0, a copy) and DEPTH_MIP_LEVELS coarser levels,
    level 0 padded with zeros to a multiple of 2^DEPTH_MIP_LEVELS so every level is
    exactly half the one before (texel i of level l covers AO texels i * 2^l ...; a
    sample inside the image always finds its texel).  The levels lie side by side in one
    r32float texture of one MIP level, `texture` (wgsl/depth_mips_atlas.wgsl: level 0 at
    the origin, the others in a column beside it), since wgpu's OpenGL backend reads a
    texture's coarser MIP levels wrongly; `all` views it (the HBAO pass reads it)."""

    def __init__(self, device, width: int, height: int):
        n = 2**DEPTH_MIP_LEVELS
        self.size = (-(-width // n) * n, -(-height // n) * n)  # level 0's
        label = f"view_z mips {self.size[0]}x{self.size[1]}"
        self.texture = device.create_texture(
            size=(self.size[0] // 2 * 3, self.size[1], 1),
            format="r32float",
            usage=TU.STORAGE_BINDING | TU.TEXTURE_BINDING | TU.COPY_DST,
            label=label,
        )
        self.all = self.texture.create_view(label=label)


class Layer2:
    """The second layer's textures, each made on first use.  At the AO resolution
    ceil(size / f): its view z (view_z_low, what the HBAO pass reads) and, for a layer
    peeled from a mesh, its G-buffer and depth buffer (gbuffer_low, depth_low): the peel
    rasterises there directly (PeelPass), its sample points the centres of layer 1's
    source texels f*i.  At full size, for a layer 2 given (ao_from_gbuffer / encode_ao
    depth2): its G-buffer and view z (gbuffer, view_z), which DownsamplePass takes to
    view_z_low through the same texel of each block as layer 1.  At f = 1 the two sets
    are the same textures (and the depth buffer layer 1's, `depth`).  And both layers'
    view z at the AO resolution as one texture (pair: LayerPairPass; rg32float, or
    rgba32float where the device cannot store rg32float: PAIR_FORMATS)."""

    def __init__(self, device, width: int, height: int, factor: int = 1, depth=None, pair_format="rg32float"):
        self._device, self.width, self.height, self.factor = device, width, height, factor
        self.pair_format = pair_format
        self.low_width, self.low_height = -(-width // factor), -(-height // factor)
        self._depth = depth

    def _texture(self, w: int, h: int, fmt: str, usage, label: str):
        return self._device.create_texture(size=(w, h, 1), format=fmt, usage=usage, label=f"{label} {w}x{h}")

    def _gbuffer(self, w: int, h: int, what: str):
        usage = TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING | TU.COPY_SRC | TU.COPY_DST
        return self._texture(w, h, "rgba32float", usage, f"gbuffer layer 2{what}")

    def _view_z(self, w: int, h: int, what: str):
        # the peel pass's second colour target, or the layer-2 linearisation's / downsample's output
        usage = TU.RENDER_ATTACHMENT | TU.STORAGE_BINDING | TU.TEXTURE_BINDING | TU.COPY_SRC
        return self._texture(w, h, "r32float", usage, f"view_z layer 2{what}")

    @cached_property
    def gbuffer(self):
        return self._gbuffer(self.width, self.height, "")

    @cached_property
    def view_z(self):
        return self._view_z(self.width, self.height, "")

    @cached_property
    def gbuffer_low(self):
        if self.factor == 1:
            return self.gbuffer
        return self._gbuffer(self.low_width, self.low_height, f" 1/{self.factor}")

    @cached_property
    def view_z_low(self):
        if self.factor == 1:
            return self.view_z
        return self._view_z(self.low_width, self.low_height, f" 1/{self.factor}")

    @cached_property
    def pair(self):
        # both layers' view z in one texel at the AO resolution (LayerPairPass): the
        # two-layer march loads one texel per sample instead of two r32float
        usage = TU.STORAGE_BINDING | TU.TEXTURE_BINDING | TU.COPY_SRC
        return self._texture(self.low_width, self.low_height, self.pair_format, usage, f"view_z pair 1/{self.factor}")

    @cached_property
    def depth_low(self):
        """The peel's depth buffer (layer 1's at f = 1: each G-buffer pass clears it)."""
        if self.factor == 1:
            return self._depth
        return self._texture(self.low_width, self.low_height, "depth32float", TU.RENDER_ATTACHMENT, "zbuffer layer 2")


# The layer pair's formats: rg32float where the device stores it (Vulkan, Metal, D3D12),
# else rgba32float (wgpu's OpenGL backend, WebGPU compatibility mode): the same values in .xy.
PAIR_FORMATS = ("rg32float", "rgba32float")


def pair_format(device) -> str:
    """The layer pair's format on `device`: rg32float if a compute shader may write it
    as a storage texture there, else rgba32float."""
    store = {"access": "write-only", "format": "rg32float", "view_dimension": "2d"}
    try:
        entry = {"binding": 0, "visibility": wgpu.ShaderStage.COMPUTE, "storage_texture": store}
        device.create_bind_group_layout(entries=[entry], label="rg32float storage probe")
    except wgpu.GPUValidationError:
        return "rgba32float"
    return "rg32float"


class Resources:
    """Everything a Renderer keeps between calls on one device."""

    MAX_SIZES = 4  # image sizes whose textures are kept
    MAX_STAGING = 16  # free read-back buffers kept, all sizes together
    MAX_KERNELS = 16
    MAX_NOISE = 8

    def __init__(self, device, pair_format: str = "rg32float"):
        self.device = device
        self.pair_format = pair_format  # the layer pair's format (PAIR_FORMATS)
        self.targets = LRU(self.MAX_SIZES)
        self._staging: OrderedDict = OrderedDict()  # (nbytes, serial) -> free MAP_READ buffer
        self._serial = 0
        self.staging_created = 0  # read-back buffers made (pool misses)
        self.kernels = LRU(self.MAX_KERNELS)
        self.noise = LRU(self.MAX_NOISE)
        self._unread_pair = None
        # a tile list's indirect dispatch: at most this many workgroups per dimension (a
        # test lowers it to make lists of several rows on small images)
        self.max_groups = int(device.limits["max-compute-workgroups-per-dimension"])
        self._tile_headers: dict = {}

    def tile_header(self, rows: int):
        """What a tile list's header starts each frame from (wgsl/tile_list.wgsl): no
        columns, `rows` rows, z = 1, no tiles; made once per row count."""
        if rows not in self._tile_headers:
            header = np.array([0, rows, 1, 0], np.uint32)
            label = f"tile list header, {rows} rows"
            self._tile_headers[rows] = self.device.create_buffer_with_data(data=header, usage=BU.COPY_SRC, label=label)
        return self._tile_headers[rows]

    def targets_for(self, width: int, height: int, factor: int = 1) -> Targets:
        make = lambda: Targets(self.device, width, height, factor, self.pair_format)
        return self.targets.get((width, height, factor), make)

    def unread_pair_view(self):
        """A 1x1 texture of the layer pair's format for the HBAO pass's layer-2 binding where
        one layer is marched (the shader never reads it; the binding needs the format), made once."""
        if self._unread_pair is None:
            usage = TU.TEXTURE_BINDING | TU.STORAGE_BINDING
            tex = self.device.create_texture(size=(1, 1, 1), format=self.pair_format, usage=usage, label="unread pair")
            self._unread_pair = tex.create_view(label="unread pair")
        return self._unread_pair

    def noise_view(self, kind: str, seed: int, shift: int = 0):
        """The noise texture, rolled by `shift` texels on both axes (a guard band's margin in
        AO texels, params.shift_noise), so the image's pixels keep their noise."""
        shift %= NOISE_SIZE

        def make():
            data = shift_noise(noise_texture(kind, NOISE_SIZE, seed), shift)
            data = np.ascontiguousarray(data, dtype=np.float32)
            tex = self.device.create_texture(
                size=(NOISE_SIZE, NOISE_SIZE, 1),
                format="rgba32float",
                usage=TU.TEXTURE_BINDING | TU.COPY_DST,
                label=f"noise {kind} {seed}" + (f" shifted {shift}" if shift else ""),
            )
            self.device.queue.write_texture(
                {"texture": tex}, data, {"bytes_per_row": NOISE_SIZE * 16}, (NOISE_SIZE, NOISE_SIZE, 1)
            )
            return tex.create_view(label=tex.label)

        return self.noise.get((kind, seed, shift), make)

    def kernel_buffer(self, half_weights: np.ndarray):
        """The blur's `Kernel` uniform (64 f32 slots) holding these half-weights."""

        def make():
            w = np.zeros(64, dtype=np.float32)
            w[: len(half_weights)] = half_weights
            return self.device.create_buffer_with_data(data=w, usage=BU.UNIFORM, label=f"blur kernel r{len(w) - 1}")

        return self.kernels.get(tuple(np.round(half_weights, 12)), make)

    def staging(self, nbytes: int):
        """A MAP_READ buffer of nbytes, from the pool or new; give it back with release()."""
        for key in self._staging:
            if key[0] == nbytes:
                return self._staging.pop(key)
        self.staging_created += 1
        return self.device.create_buffer(size=nbytes, usage=BU.MAP_READ | BU.COPY_DST, label=f"staging {nbytes} B")

    def release(self, buf) -> None:
        """Return a staging buffer to the pool; beyond MAX_STAGING the least recently
        returned one is destroyed."""
        self._serial += 1
        self._staging[(buf.size, self._serial)] = buf
        while len(self._staging) > self.MAX_STAGING:
            self._staging.popitem(last=False)[1].destroy()

    @property
    def staging_count(self) -> int:
        return len(self._staging)
