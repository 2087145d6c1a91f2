#!/usr/bin/env bash
# Builds fmusim 0.0.39 (the Modelica Reference-FMUs' simulator, sources in this folder with
# their licence, LICENSE.txt) into target/fmusim/fmusim with gcc and Debian's libxml2, zlib,
# minizip and SUNDIALS (packages libxml2-dev zlib1g-dev libminizip-dev libsundials-dev).
# Debian's SUNDIALS is 6.4, whose SUNContext_Create takes NULL where 7.x takes SUN_COMM_NULL.
# Exits 3 (with the reason) when a library is missing, so that a test can tell a skip from
# a failure; prints the path of the binary.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="$here/../../target/fmusim"
mkdir -p "$out"
bin="$out/fmusim"
for h in /usr/include/libxml2/libxml/parser.h /usr/include/minizip/unzip.h /usr/include/zlib.h /usr/include/cvode/cvode.h; do
  if [ ! -f "$h" ]; then
    echo "fmusim needs $h (Debian: libxml2-dev zlib1g-dev libminizip-dev libsundials-dev)" >&2
    exit 3
  fi
done
newest=$(find "$here" -name '*.[ch]' -newer "$bin" 2>/dev/null | head -1 || true)
if [ ! -x "$bin" ] || [ -n "$newest" ]; then
  gcc -O2 -w -DFMUSIM_VERSION='"0.0.39"' -DSUN_COMM_NULL=NULL \
    -I"$here/include" -I"$here/fmusim" -I/usr/include/libxml2 -I/usr/include/minizip \
    -o "$bin" "$here"/src/*.c "$here"/fmusim/*.c \
    -lxml2 -lminizip -lz -lsundials_cvode -lsundials_nvecserial -lsundials_sunlinsoldense \
    -lsundials_sunmatrixdense -lm -ldl
fi
echo "$(cd "$out" && pwd)/fmusim"
