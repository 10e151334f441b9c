#!/bin/sh
# Builds arm_bench.cpp against the Pinocchio of the `pin` wheel and runs it
# on an arm's shipped description (host/robots/; default the Panda).
#
#   host/benches/pinocchio/run.sh [--arm panda|fr3] [REPETITIONS [ALGO]]
#   host/benches/pinocchio/run.sh --build   (build only)
#
# The wheel lives in a virtual environment (default $CARGO_TARGET_DIR/venv-pin,
# or target/venv-pin; set PIN_VENV to use another), made on first use with
#   python3 -m venv DIR && DIR/bin/pip install pin==4.1.0 example-robot-data==6.0.0 cmeel-eigen cmeel-urdfdom-headers
# (the wheel ships Pinocchio's headers and shared libraries under
# site-packages/cmeel.prefix; the headers of its Eigen and urdfdom
# dependencies come from cmeel-eigen and cmeel-urdfdom-headers).
#
# Two builds, both printed:
#   pinocchio-lib  -O3, PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION as the wheel's
#                  CMake package sets it: the algorithms run from the wheel's
#                  own compiled libpinocchio_default.so;
#   pinocchio-hdr  -O3, no template instantiation: the algorithms compiled
#                  from the headers into the benchmark, so they inline.
# Both for the wheel's instruction set: with -march=native (AVX2 or AVX-512
# here) the benchmark's Eigen objects no longer match those of the wheel's
# compiled URDF parser and the program crashes in ~Model.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
target=${CARGO_TARGET_DIR:-$root/target}
venv=${PIN_VENV:-$target/venv-pin}
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q pin==4.1.0 example-robot-data==6.0.0 cmeel-eigen cmeel-urdfdom-headers
fi
site=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
prefix=$site/cmeel.prefix
arm=panda
if [ "${1:-}" = --arm ]; then
    arm=${2:-}
    shift 2 || true
fi
case $arm in
    panda | fr3) ;;
    *) echo "usage: run.sh [--arm panda|fr3] [REPETITIONS [crba|rnea|jacobian]] | --build" >&2; exit 2 ;;
esac
urdf=$root/host/robots/$arm.urdf
out=$target/pinocchio-bench
mkdir -p "$out"
common="-std=c++17 -O3 -DNDEBUG -I$prefix/include -I$prefix/include/eigen3 -I$prefix/include/urdfdom_headers -I$prefix/include/urdfdom
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12
  -DPINOCCHIO_WITH_URDFDOM -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3
  -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0"
libs="-L$prefix/lib -Wl,-rpath,$prefix/lib -lpinocchio_parsers -lpinocchio_default -lurdfdom_model -lboost_filesystem -lboost_serialization"
src=$here/arm_bench.cpp
if [ ! -x "$out/arm_bench_lib" ] || [ "$src" -nt "$out/arm_bench_lib" ]; then
    # shellcheck disable=SC2086
    g++ $common -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION "$src" -o "$out/arm_bench_lib" $libs
fi
if [ ! -x "$out/arm_bench_hdr" ] || [ "$src" -nt "$out/arm_bench_hdr" ]; then
    # shellcheck disable=SC2086
    g++ $common "$src" -o "$out/arm_bench_hdr" $libs
fi
if [ "${1:-}" = --build ]; then
    exit 0
fi
reps=${1:-15}
case $reps in
    '' | *[!0-9]* | 0 | 0*) echo "usage: run.sh [REPETITIONS [crba|rnea|jacobian]] | --build" >&2; exit 2 ;;
esac
case ${2:-} in
    '' | crba | rnea | jacobian) ;;
    *) echo "usage: run.sh [REPETITIONS [crba|rnea|jacobian]] | --build" >&2; exit 2 ;;
esac
"$out/arm_bench_lib" "$arm" "$urdf" "$here/configs.txt" "$reps" ${2:+"$2"} | sed 's/^pinocchio /pinocchio-lib /'
"$out/arm_bench_hdr" "$arm" "$urdf" "$here/configs.txt" "$reps" ${2:+"$2"} | sed 's/^pinocchio /pinocchio-hdr /'
