#!/usr/bin/env bash
# Plan a grasp on the default object (config/sphere.yaml), print the verified result,
# write a picture to grasp.png. Extra arguments go to `grasp-bmi plan`.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$ROOT"
grasp-bmi plan --problem config/sphere.yaml --plot grasp.png "$@"
echo "picture: $ROOT/grasp.png" >&2
