#!/usr/bin/env bash
# Fetch the wheels bench/gpu.sh installs on the GPU image (Python 3.12, jax and torch present, no
# internet) into sets under .whl/, so that each `device` call carries only the sets it needs within
# the 64 MiB limit (gpu.sh installs every set that came), and the GL loader debs into .gl/.
#   bash bench/fetch_gpu_wheels.sh
# Sets (MiB): .whl/jax 7 (flax, optax, orbax and their needs: every stage), .whl/sim 27 (MuJoCo,
# MJX, metaworld), .whl/torch 9 (diffusers, peft, open-clip-torch's BPE vocabulary), .whl/dmc 22 (dm_control, lxml),
# .whl/tensorstore 21 (orbax's store; the image has one: carry it only if the image's fails),
# .whl/ray 22 (Ray core for the grids, which the image lacks: its 81 MB wheel unpacked without the
# Java jars and the libraries on top of core (data, serve, train, tune, rllib, llm), binaries
# stripped, one .tar.xz that gpu.sh unpacks into its site folder; plus Ray's small needs).
# Trimmed: mujoco's experimental/ and C headers, dm_control's locomotion/manipulation/composer/
# blender (the suite needs none), and metaworld's textures are shrunk to at most 256 px (the
# benchmarks time rendering at the same resolution; pixel-parity tests run on CPU, not here).
set -euo pipefail
cd "$(dirname "$0")/.."
grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo /.whl/ >> .git/info/exclude
grep -qx '/.gl/' .git/info/exclude 2>/dev/null || echo /.gl/ >> .git/info/exclude
rm -rf .whl && mkdir -p .whl .gl

fetch() {  # fetch SET NAME==VERSION...
  local set=$1; shift
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux_2_12_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d ".whl/$set" "$@"
}
fetch tensorstore tensorstore==0.1.87
fetch jax flax==0.12.8 optax==0.2.9 orbax-checkpoint==0.12.13 chex==0.1.92 treescope==0.1.11 \
  etils==1.15.0 humanize==4.17.0 msgpack==1.2.4 simplejson==4.3.0 aiofiles==25.1.0 toolz==1.2.0 \
  tensorboardx==2.6.5 protobuf==7.37.0 psutil==7.2.2 prometheus-client==0.27.0 \
  importlib-resources==7.1.0 zipp==4.1.2 fsspec==2026.9.0 rich==15.0.0 markdown-it-py mdurl pygments imageio
fetch sim mujoco==3.17.0 mujoco-mjx==3.17.0 trimesh==5.2.5 metaworld==3.1.1 gymnasium farama-notifications importlib-metadata \
  glfw pyopengl
fetch torch diffusers==0.43.0 peft==0.22.0 open-clip-torch==3.3.0  # open-clip: only its CLIP BPE vocabulary
fetch dmc dm-control==1.0.50 dm-env dm-tree lxml==6.2.1
fetch ray ray==2.61.0 click jsonschema jsonschema-specifications referencing rpds-py attrs

pack_ray() {  # the Ray wheel -> .whl/ray/ray-<version>-core.tar.xz (trimmed and stripped, as installed)
  local whl; whl=$(ls .whl/ray/ray-*.whl)
  local dir; dir=$(mktemp -d)
  (cd "$dir" && unzip -q "$OLDPWD/$whl" && rm -rf ray/jars ray/rllib ray/data ray/serve ray/train ray/tune ray/llm &&
    strip --strip-unneeded ray/_raylet.so ray/core/src/ray/raylet/raylet ray/core/src/ray/gcs/gcs_server &&
    tar cf - . | xz -9 -T0 > "$OLDPWD/${whl%%-cp*}-core.tar.xz")
  rm -rf "$dir" "$whl"
}
pack_ray

trim() {  # trim WHEEL_GLOB PATH...   (paths inside the wheel to delete)
  local whl; whl=$(ls .whl/*/$1); shift
  local dir; dir=$(mktemp -d)
  (cd "$dir" && unzip -q "$OLDPWD/$whl" && rm -rf "$@")
  if [[ $whl == *metaworld* ]]; then
    python3 - "$dir" <<'EOF'
import pathlib, sys
from PIL import Image
for png in pathlib.Path(sys.argv[1]).rglob("*.png"):
    im = Image.open(png)
    if max(im.size) > 256:
        im.thumbnail((256, 256))
        im.save(png, optimize=True)
EOF
  fi
  rm "$whl" && (cd "$dir" && zip -q -r -9 "$OLDPWD/$whl" .) && rm -rf "$dir"
}
trim 'mujoco-3*.whl' mujoco/experimental mujoco/include
trim 'dm_control-*.whl' dm_control/locomotion dm_control/manipulation dm_control/composer dm_control/blender
trim 'metaworld-*.whl'
du -sh .whl/*

if ! ls .gl/*.deb >/dev/null 2>&1; then
  mkdir -p /tmp/amd64/partial
  o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
  apt-get $o update -qq
  (cd .gl && apt-get $o download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
fi
