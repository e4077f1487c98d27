#!/usr/bin/env bash
# Installs the Debian 12 packages glomesh builds and tests with. Idempotent: when every package is
# already installed it touches nothing (no apt-get update), so repeated runs cost a second.
set -euo pipefail

packages=(
  build-essential pkg-config      # C++ compiler for the cxx bridge
  libceres-dev libgoogle-glog-dev libgflags-dev   # Ceres 2.1 (bundle adjustment, global positioning)
  libcgal-dev libgmp-dev libmpfr-dev               # CGAL 5.5 (Delaunay, mesh predicates) and its exact number types
  libeigen3-dev                   # Ceres and CGAL headers include Eigen
  libsqlite3-dev                  # COLMAP database reader (rusqlite links the system SQLite)
  colmap                          # COLMAP 3.8: reference runs and model_analyzer checks in tests
  mesa-vulkan-drivers libvulkan1  # lavapipe: software Vulkan for wgpu when there is no GPU
  chromium                        # headless: the test that opens reconstruct's report.html
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} Debian packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
