#!/usr/bin/env bash
# Set up SALT-ROS from nothing but Python 3.11, gcc, cmake and ninja: a .venv with the
# pinned packages (ROS 2 Jazzy wheels, torch, ...), salt_msgs built with ament_cmake +
# rosidl into the venv, and every Python package installed editable. Idempotent: each
# step runs again only when its inputs changed (a second run takes a few seconds).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV="$ROOT/.venv"
STAMPS="$VENV/.salt-setup"
PYTHON_BIN=${PYTHON:-$(command -v python3.11 || command -v python3)}
log() { echo "[setup] $*" >&2; }
hash_of() { cat "$@" | sha256sum | cut -d' ' -f1; }
fresh() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }
stamp() { mkdir -p "$STAMPS"; echo "$2" > "$STAMPS/$1"; }
started=$SECONDS

"$PYTHON_BIN" -c 'import sys; assert sys.version_info[:2] == (3, 11), sys.version' \
  || { echo "SALT-ROS needs Python 3.11 (the ROS 2 Jazzy wheels are cp311)" >&2; exit 1; }
for tool in cmake ninja gcc; do command -v $tool >/dev/null || { echo "missing build tool: $tool" >&2; exit 1; }; done
[ -x "$VENV/bin/python" ] || { log "creating $VENV"; "$PYTHON_BIN" -m venv "$VENV"; }
PY="$VENV/bin/python"

# 1. Pinned packages (a full freeze: the same versions on every machine).
req_hash=$(hash_of "$ROOT/requirements.txt")
if ! fresh requirements "$req_hash"; then
  log "installing pinned packages (first time: ~3 GB, a few minutes)"
  "$PY" -m pip install --quiet --disable-pip-version-check -r "$ROOT/requirements.txt"
  # SAM 2 builds against the installed torch; its CUDA extension is not needed.
  SAM2_BUILD_CUDA=0 "$PY" -m pip install --quiet --disable-pip-version-check --no-build-isolation --no-deps \
    "sam2==1.1.0"
  # The ROS wheels' CMake exports name the wheel-build machine's Python/numpy include dirs.
  py_include=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
  np_include=$("$PY" -c 'import numpy; print(numpy.get_include())')
  { grep -rlE "/opt/python/cp311-cp311/(include|lib)" --include='*.cmake' "$VENV/share" 2>/dev/null || true; } \
    | xargs -r sed -i -e "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g" \
                      -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_include#g"
  rm -f "$STAMPS/salt_msgs" "$STAMPS/tf2_msgs"
  stamp requirements "$req_hash"
fi

# 2. salt_msgs, and tf2_msgs (TFMessage for /tf_static: the ROS wheels lack it): ament_cmake + rosidl,
#    installed into the venv (the venv is the ROS prefix).
for iface in salt_msgs tf2_msgs; do
  msgs_hash=$(hash_of "$ROOT"/src/$iface/CMakeLists.txt "$ROOT"/src/$iface/package.xml "$ROOT"/src/$iface/msg/*.msg)
  if ! fresh $iface "$msgs_hash"; then
    log "building $iface"
    build="$ROOT/build/$iface"
    rm -rf "$build"; mkdir -p "$build"
    (cd "$build" && PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" \
       cmake -G Ninja "$ROOT/src/$iface" -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$PY" \
         -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release > cmake.log 2>&1 \
       && ninja > ninja.log 2>&1 && ninja install > install.log 2>&1) \
      || { echo "$iface build failed; logs in $build" >&2; tail -30 "$build"/*.log >&2; exit 1; }
    stamp $iface "$msgs_hash"
  fi
done

# 3. The Python packages, editable. --no-deps: their declared dependencies are all pinned in
#    requirements.txt (step 1), so nothing is resolved or downloaded here; --no-build-isolation: the
#    venv's pinned setuptools builds them, offline. setup.py / setup.cfg / package.xml are for colcon
#    (README: Building with colcon).
packages=$(ls -d "$ROOT"/src/*/pyproject.toml | xargs -n1 dirname | sort)
pkg_hash=$(hash_of $(for p in $packages; do for f in pyproject.toml setup.py setup.cfg package.xml; do
  [ -f "$p/$f" ] && echo "$p/$f"; done; done))
if ! fresh packages "$pkg_hash"; then
  log "installing the SALT-ROS packages"
  args=(); for p in $packages; do args+=(-e "$p"); done
  "$PY" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation "${args[@]}"
  stamp packages "$pkg_hash"
fi

# 4. The browser UI bundle (npm registry only), when the UI package is there.
if [ -x "$ROOT/src/salt_ui/build.sh" ] && command -v npm >/dev/null; then
  "$ROOT/src/salt_ui/build.sh" >&2
fi
# 5. Numba's caches: the graph's compiled kernels (renderer, colours, watershed, merges, ground regions)
#    take ~50 s to compile on first use; compile them here, on a 3-frame simulated bag, so that a
#    newcomer's first `salt label` runs at the speed the README gives. Redone when a kernel's source changes.
kernels_hash=$(hash_of $(grep -rl --include='*.py' '@njit' "$ROOT/src" | sort))
if ! fresh numba_cache "$kernels_hash"; then
  log "compiling the numba kernels once (~1 minute)"
  warm=$(mktemp -d)
  if "$VENV/bin/salt" sim --scenario urban --lidar hdl64 --frames 3 --density 0.1 --seed 1 --out "$warm/warm.mcap" \
       > "$warm/sim.log" 2>&1 \
     && "$VENV/bin/salt" label "$warm/warm.mcap" --out "$warm/run" > "$warm/label.log" 2>&1; then
    stamp numba_cache "$kernels_hash"
    rm -rf "$warm"
  else
    log "warning: warming the numba caches failed (logs in $warm); the first salt label compiles them"
  fi
fi
log "ready in $((SECONDS - started)) s"
