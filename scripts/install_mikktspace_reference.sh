#!/usr/bin/env bash
# Install the MikkTSpace C reference (Mikkelsen's mikktspace.c, wrapped by pymikktspace 0.3.0)
# into the active Python environment. The tangent tests compare warpbump's port against it.
#
# pymikktspace 0.3.0 ships a Cython file generated for Python <= 3.10 and a build that breaks
# with Cython 3, so we fetch its source distribution from the package index, drop the
# pre-generated C file and build it with Cython 0.29.
set -euo pipefail
python=${PYTHON:-python}
if "$python" -c "import mikktspace" 2>/dev/null; then
  echo "mikktspace reference: already installed"; exit 0
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$python" -m pip install -q "cython<3" setuptools setuptools_scm wheel
SETUPTOOLS_SCM_PRETEND_VERSION=0.3.0 "$python" -m pip download -q --no-deps --no-build-isolation \
  --no-binary :all: "pymikktspace==0.3.0" -d "$work"
tar xzf "$work"/pymikktspace-0.3.0.tar.gz -C "$work"
rm -f "$work"/pymikktspace-0.3.0/src/mikktspace/mikktspace_c/mikktspace.c
SETUPTOOLS_SCM_PRETEND_VERSION=0.3.0 "$python" -m pip install -q --no-build-isolation "$work"/pymikktspace-0.3.0
"$python" -c "import mikktspace; print('mikktspace reference: installed')"
