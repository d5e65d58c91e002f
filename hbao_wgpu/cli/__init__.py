"""Command line: `hbao-wgpu render [MESH] [options]` and `hbao-wgpu batch`.

The parser is built here from each command's module (`render`, `batch`;
`render_scene` for a scene file, `common` for the settings flags both take), and
`main` turns bad input, an unwritable output or running out of memory into one
line on stderr and an exit status."""

from __future__ import annotations

import argparse
import sys

from .batch import add_batch_parser
from .common import compile_notice, settings_from_args
from .render import add_render_parser

__all__ = ["build_parser", "compile_notice", "main", "settings_from_args"]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hbao-wgpu", description="Horizon-based ambient occlusion on the GPU (wgpu).")
    sub = ap.add_subparsers(dest="command", required=True)
    add_render_parser(sub)
    add_batch_parser(sub)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as e:  # bad input, or an output that cannot be written
        print(f"hbao-wgpu: error: {e}", file=sys.stderr)
        return 2
    except MemoryError as e:  # the host's or the GPU's (wgpu.GPUOutOfMemoryError): one line, no traceback
        print(f"hbao-wgpu: error: {_out_of_memory(e)}", file=sys.stderr)
        return 3
    except Exception as e:
        if not _gpu_allocation_failed(e):
            raise
        print(f"hbao-wgpu: error: {_out_of_memory(e)}", file=sys.stderr)
        return 3


def _gpu_allocation_failed(e: Exception) -> bool:
    """wgpu-native reports a texture or buffer it cannot allocate as a GPUValidationError
    "Not enough memory left", not a GPUOutOfMemoryError (--width 16384 --height 16384
    under a 4 GiB address space printed its traceback:
    tests/cpu/test_reliability_26.py::test_cli_gpu_allocation_failure_is_one_line)."""
    return type(e).__name__ == "GPUValidationError" and "not enough memory left" in str(e).lower()


def _out_of_memory(e: Exception) -> str:
    """The one-line message of a MemoryError or a failed GPU allocation
    (tests/cpu/test_reliability_26.py::test_cli_out_of_memory_is_one_line)."""
    gpu = type(e).__name__ == "GPUOutOfMemoryError" or _gpu_allocation_failed(e)
    where = "GPU memory" if gpu else "memory"
    detail = " ({})".format("; ".join(ln.strip() for ln in str(e).splitlines() if ln.strip())) if str(e) else ""
    return (
        f"out of {where}{detail}: use a smaller --width / --height, a coarser mesh or fewer meshes, "
        "or a machine with more memory"
    )
