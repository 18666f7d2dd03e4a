#!/usr/bin/env bash
# Installs the Khronos glTF validator (npm package gltf-validator) in DIR and prints the
# environment that lets core's glTF test run it:
#   eval "$(.ci/gltf-validator.sh DIR)"
# The test runs `node core/tests/gltf_validate.js $LUMITEXEL_GLTF_VALIDATOR FILE.gltf` and,
# with CI=true, fails when the variable is unset. Needs node and npm (Debian: nodejs, npm);
# a package already in DIR is used as it is.
set -euo pipefail
dir=${1:?usage: $0 DIR}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
version=2.0.0-dev.3.10
package="$dir/node_modules/gltf-validator"
if [ ! -f "$package/package.json" ]; then
  npm install --silent --no-audit --no-fund --prefix "$dir" "gltf-validator@$version" >&2
fi
if [ ! -f "$package/index.js" ]; then
  echo "gltf-validator: $package/index.js is missing; the package's layout changed" >&2
  exit 1
fi
echo "export LUMITEXEL_GLTF_VALIDATOR=$package"
