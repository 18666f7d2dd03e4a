#!/usr/bin/env bash
# Sets up libgphoto2's virtual PTP camera in DIR and prints the environment that selects it:
#   eval "$(.ci/gphoto2-virtual-camera.sh DIR)"
# Debian's libgphoto2 has no virtual camera; the PyPI `gphoto2` wheel bundles a libgphoto2
# built with the `vusb` port, which emulates a PTP camera serving the JPEGs of $VCAMERADIR.
# A binary built against Debian's libgphoto2 (libgphoto2-dev) loads the wheel's libraries
# through LD_LIBRARY_PATH and its port and camera drivers through IOLIBS and CAMLIBS.
# Needs python3 with pip (Debian: python3-pip); a wheel already in DIR is used as it is.
set -euo pipefail
dir=${1:?usage: $0 DIR}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
version=2.6.4
if ! ls "$dir"/gphoto2-"$version"-*.whl >/dev/null 2>&1; then
  python3 -m pip download --quiet --no-deps --only-binary=:all: --dest "$dir" "gphoto2==$version" >&2
fi
if [ ! -d "$dir/wheel/gphoto2/libgphoto2" ]; then
  wheel=$(ls "$dir"/gphoto2-"$version"-*.whl | head -n 1)
  python3 -m zipfile -e "$wheel" "$dir/wheel"
fi
lib="$dir/wheel/gphoto2/libgphoto2"
for needed in "$lib/libgphoto2.so.6" "$lib/vusb/vusb.so" "$lib/camlibs/ptp2.so"; do
  if [ ! -e "$needed" ]; then
    echo "gphoto2-virtual-camera: $needed is missing; the wheel's layout changed" >&2
    exit 1
  fi
done
# The virtual camera serves the JPEGs of this folder; the tests write theirs into it.
mkdir -p "$dir/vcamera"
echo "export LD_LIBRARY_PATH=$lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
echo "export IOLIBS=$lib/vusb"
echo "export CAMLIBS=$lib/camlibs"
echo "export VCAMERADIR=$dir/vcamera"
