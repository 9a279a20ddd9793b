#!/usr/bin/env bash
# Install the real furniture models of the `furnished` house style: Debian's
# sweethome3d-furniture package (Sweet Home 3D's additional models: about
# 820 OBJ + MTL models, CC-BY 3.0 and CC0), downloaded, checked against its
# sha256 and unpacked into <dir> (default datasets/furniture) as one
# directory per library, with the package's copyright file beside them.
# Needs curl or apt-get, and python3 (to unzip the libraries). Idempotent:
# a directory that already holds the libraries is left as it is.
set -euo pipefail

DIR="${1:-datasets/furniture}"
VERSION="1.8-1"
DEB="sweethome3d-furniture_${VERSION}_all.deb"
URL="http://deb.debian.org/debian/pool/main/s/sweethome3d-furniture/${DEB}"
SHA256="3ccb90c63f9525e887a767b9cd5c8b6933b8b6b2973a615a5359ee68a2118668"
OUT="$DIR/sweethome3d"

if [ -f "$OUT/.installed-$VERSION" ]; then
    echo "furniture: $OUT already holds sweethome3d-furniture $VERSION"
    exit 0
fi
mkdir -p "$DIR"
WORK="$DIR/.install-$$"
rm -rf "$WORK"
mkdir "$WORK"
trap 'rm -rf "$WORK"' EXIT

echo "furniture: downloading $DEB (120 MB)"
if ! (cd "$WORK" && curl -fsSL -o "$DEB" "$URL"); then
    echo "furniture: $URL failed; trying apt-get download"
    (cd "$WORK" && apt-get download "sweethome3d-furniture=$VERSION")
fi
echo "$SHA256  $WORK/$DEB" | sha256sum -c --quiet - || {
    echo "furniture: $DEB does not have the expected sha256 $SHA256" >&2
    exit 1
}

mkdir -p "$WORK/deb"
if command -v dpkg-deb >/dev/null; then
    dpkg-deb -x "$WORK/$DEB" "$WORK/deb"
else
    (cd "$WORK/deb" && ar x "../$DEB" && tar xf data.tar.*)
fi
SRC="$WORK/deb/usr/share/sweethome3d/furniture"
mkdir -p "$WORK/out"
python3 - "$SRC" "$WORK/out" <<'PY'
import pathlib, sys, zipfile
src, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
libs = sorted(src.glob("*.sh3f"))
if not libs:
    sys.exit(f"furniture: no .sh3f library in {src}")
for lib in libs:
    dest = out / lib.stem
    with zipfile.ZipFile(lib) as z:
        for name in z.namelist():
            target = (dest / name).resolve()
            if not str(target).startswith(str(dest.resolve())):
                sys.exit(f"furniture: {lib.name} holds a path outside its directory: {name}")
        z.extractall(dest)
    print(f"furniture: {lib.stem}: {len(list(dest.rglob('*.obj')))} OBJ models")
PY
cp "$WORK/deb/usr/share/doc/sweethome3d-furniture/copyright" "$WORK/out/COPYRIGHT"
touch "$WORK/out/.installed-$VERSION"
rm -rf "$OUT"
mv "$WORK/out" "$OUT"
echo "furniture: installed in $OUT (licences: $OUT/COPYRIGHT and each library's LICENSE.TXT)"
