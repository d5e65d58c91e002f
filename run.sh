#!/usr/bin/env bash
# Sets everything up on a fresh Debian machine and runs one job:
#   bash run.sh demo   # render the built-in demo scene to demo_ao.png
#   bash run.sh test   # run the test suite
#   bash run.sh lint   # ruff (lint and format check) and mypy
#   bash run.sh render MESH --out ao.png   # any other job: the hbao-wgpu command
#                                          # (render, batch, --help), run in the caller's folder
# Installs what is missing: python3-venv, a virtual environment (.venv) with
# the package (a real, non-editable install), and Mesa's lavapipe Vulkan
# driver when wgpu finds no adapter.
set -euo pipefail
caller="$(pwd)"
cd "$(dirname "$0")"
repo="$(pwd)"
job="${1:-demo}"; shift || true
SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
apt_updated=""
apt_install() {
    [ -n "$apt_updated" ] || { $SUDO apt-get update -qq; apt_updated=1; }
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "$@"
}

if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' >/dev/null 2>&1; then
    apt_install python3-venv
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
case "$job" in
    test) extras="test,reference,dask,pygfx" ;;
    lint) extras="lint" ;;
    *) extras="reference" ;;
esac
# A regular install (not editable): tests run against the installed copy, shaders
# included.  The package is reinstalled only when its sources changed since the last
# install; an extra not yet installed gets its requirements alone (no reinstall), so
# switching between jobs installs nothing once each job's extras are there.
stamp=.venv/.hbao-source-hash    # the sources' hash at the last install
have=.venv/.hbao-extras          # the extras installed since then, one a line
requirements() {  # the requirements of the project itself ("base") or of the extras named, one a line
    .venv/bin/python - "$@" <<'PY'
import sys, tomllib
project = tomllib.load(open("pyproject.toml", "rb"))["project"]
for name in sys.argv[1:]:
    print("\n".join(project["dependencies"] if name == "base" else project["optional-dependencies"][name]))
PY
}
hash=$(cat pyproject.toml $(find hbao_wgpu wgsl -type f \( -name '*.py' -o -name '*.wgsl' \) | sort) | sha256sum | cut -c1-16)
if [ "$(cat "$stamp" 2>/dev/null)" != "$hash" ]; then
    rm -f "$stamp" "$have"
    mapfile -t reqs < <(requirements base ${extras//,/ })
    .venv/bin/python -m pip install -q "${reqs[@]}"
    .venv/bin/python -m pip install -q --force-reinstall --no-deps . >/dev/null
    echo "$hash" > "$stamp"
    tr ',' '\n' <<<"$extras" > "$have"
else
    missing=()
    for e in ${extras//,/ }; do grep -qx "$e" "$have" 2>/dev/null || missing+=("$e"); done
    if [ "${#missing[@]}" -gt 0 ]; then
        mapfile -t reqs < <(requirements "${missing[@]}")
        .venv/bin/python -m pip install -q "${reqs[@]}"
        printf '%s\n' "${missing[@]}" >> "$have"
    fi
fi

has_adapter() {
    .venv/bin/python - <<'PY' 2>/dev/null
import sys, wgpu
a = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
# wgpu falls back to an OpenGL adapter when there is no Vulkan driver; its downlevel
# limits cannot render to rgba32float, so that does not count.
sys.exit(0 if a is not None and a.info.get("backend_type") != "OpenGL" else 1)
PY
}
if [ "$job" != lint ] && ! has_adapter; then
    echo "run.sh: no wgpu adapter found; installing Mesa's Vulkan drivers (lavapipe)"
    apt_install mesa-vulkan-drivers
    has_adapter || { echo "run.sh: still no wgpu adapter after installing mesa-vulkan-drivers" >&2; exit 1; }
fi
# XDG_RUNTIME_DIR: hbao_wgpu sets a private one itself when it is unset (hbao_wgpu/__init__.py).

case "$job" in
    demo) exec .venv/bin/hbao-wgpu render --out demo_ao.png "$@" ;;
    test) status=0; .venv/bin/pytest -p no:cacheprovider "$@" || status=$?  # not "python -m": keeps the source tree off sys.path
          [ "$status" = 0 ] || { echo "run.sh: tests failed; failure images in test-artifacts/:"; ls -R test-artifacts 2>/dev/null || echo "(none written)"; }
          exit "$status" ;;
    lint) .venv/bin/ruff check . && .venv/bin/ruff format --check . && .venv/bin/mypy ;;
    # Any other job is a hbao-wgpu command (render, batch, --help...), run where run.sh was
    # called from, so relative mesh and output paths mean what they say.
    *) cd "$caller" && exec "$repo/.venv/bin/hbao-wgpu" "$job" "$@" ;;
esac
