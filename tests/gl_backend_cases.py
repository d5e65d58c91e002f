"""Renders the GL-backend cases of tests/gpu/test_gl_backend.py on wgpu's OpenGL backend,
in a process of its own (the backend is chosen when wgpu's instance is made, before any
adapter): `python tests/gl_backend_cases.py INPUTS.npz OUT.npz`.  Writes each case's AO,
or the error it raised, so the test can compare with Vulkan or check the refusal."""

from __future__ import annotations

import json
import sys

import numpy as np
from wgpu.backends.wgpu_native.extras import set_instance_extras

set_instance_extras(backends=["GL"])

import wgpu  # noqa: E402

from hbao_wgpu.camera import Projection  # noqa: E402
from hbao_wgpu.gpu import Renderer  # noqa: E402
from hbao_wgpu.gpu.device import request_device  # noqa: E402


def gl_renderer(reads="auto") -> Renderer:
    adapters = [a for a in wgpu.gpu.enumerate_adapters_sync() if a.info.get("backend_type") == "OpenGL"]
    if not adapters:
        raise RuntimeError("wgpu found no OpenGL adapter")
    return Renderer(request_device(adapters[0]), reads=reads)


def main(inputs: str, out: str) -> None:
    from backend_cases import CASES, scene  # beside this file

    got: dict = {}
    errors: dict = {}
    data = np.load(inputs)
    try:
        r = gl_renderer()
    except Exception as e:  # the driver's refusal is a result the test checks
        errors["renderer"] = f"{type(e).__name__}: {e}"
        r = None
    if r is not None:
        got["reads"] = np.array(r.reads)
        try:  # on the same device: wgpu's GL backend shares one GL context among an adapter's devices
            Renderer(r.device, reads="storage")
        except ValueError as e:
            errors["storage"] = str(e)
        mesh, cam = scene()
        proj = Projection.from_camera(cam)
        for name, (kind, s) in CASES.items():
            try:
                if kind == "mesh":
                    got[name] = r.render(mesh, cam, s).ao
                elif kind == "encode_ao":
                    d = r.device
                    depth = d.create_texture(
                        size=(cam.width, cam.height, 1),
                        format="r32float",
                        usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
                    )
                    z = np.ascontiguousarray(data["depth"], np.float32)
                    d.queue.write_texture(
                        {"texture": depth}, z, {"bytes_per_row": 4 * cam.width}, (cam.width, cam.height, 1)
                    )
                    tex = d.create_texture(
                        size=(cam.width, cam.height, 1),
                        format="r32float",
                        usage=wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC,
                    )
                    r.encode_ao(None, depth, cam, tex, settings=s, depth_kind="linear")
                    raw = d.queue.read_texture(
                        {"texture": tex}, {"bytes_per_row": 4 * cam.width, "rows_per_image": cam.height},
                        (cam.width, cam.height, 1),
                    )  # fmt: skip
                    got[name] = np.frombuffer(raw, np.float32).reshape(cam.height, cam.width)
                else:  # a G-buffer from elsewhere: normals, depth only, or with layer 2
                    normals = None if kind == "depth_only" else data["normals"]
                    depth2 = data["depth2"] if kind == "two_layers" else None
                    got[name] = r.render_gbuffer_input(normals, data["depth"], proj, s, depth2=depth2).ao
            except Exception as e:
                errors[name] = f"{type(e).__name__}: {e}"
        try:  # the golden cases, through hb.render's own renderer (on GL: this process has no other backend)
            from golden_cases import render_cases

            got.update({f"golden:{k}": v for k, v in render_cases().items()})
        except Exception as e:
            errors["golden"] = f"{type(e).__name__}: {e}"
    np.savez(out, errors=np.array(json.dumps(errors)), **got)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
