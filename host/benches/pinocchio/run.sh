#!/bin/sh
# Builds panda_bench.cpp against the Pinocchio of the `pin` wheel and runs it.
#
#   host/benches/pinocchio/run.sh [REPETITIONS [ALGO]]
#   host/benches/pinocchio/run.sh --build   (build only; prints the URDF path)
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
urdf=$prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf
out=$target/pinocchio-bench
mkdir -p "$out"
common="-std=c++17 -O3 -DNDEBUG -I$prefix/include -I$prefix/include/eigen3 -I$prefix/include/urdfdom_headers -I$prefix/include/urdfdom
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12
  -DPINOCCHIO_WITH_URDFDOM -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3
  -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0"
libs="-L$prefix/lib -Wl,-rpath,$prefix/lib -lpinocchio_parsers -lpinocchio_default -lurdfdom_model -lboost_filesystem -lboost_serialization"
src=$here/panda_bench.cpp
if [ ! -x "$out/panda_bench_lib" ] || [ "$src" -nt "$out/panda_bench_lib" ]; then
    # shellcheck disable=SC2086
    g++ $common -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION "$src" -o "$out/panda_bench_lib" $libs
fi
if [ ! -x "$out/panda_bench_hdr" ] || [ "$src" -nt "$out/panda_bench_hdr" ]; then
    # shellcheck disable=SC2086
    g++ $common "$src" -o "$out/panda_bench_hdr" $libs
fi
if [ "${1:-}" = --build ]; then
    echo "$urdf"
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
"$out/panda_bench_lib" "$urdf" "$here/configs.txt" "$reps" ${2:+"$2"} | sed 's/^pinocchio /pinocchio-lib /'
"$out/panda_bench_hdr" "$urdf" "$here/configs.txt" "$reps" ${2:+"$2"} | sed 's/^pinocchio /pinocchio-hdr /'
