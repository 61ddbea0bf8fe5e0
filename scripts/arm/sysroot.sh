#!/bin/bash
# An armhf (Debian 12) sysroot for the cross build, outside the host's package database: apt
# resolves and downloads the :armhf packages the core, back end, tools and gtests link against
# (with a state directory of its own, so nothing is installed on the host and the amd64 -dev
# packages the ROS build needs stay), and dpkg-deb -x unpacks them into SYSROOT.
#   scripts/arm/sysroot.sh SYSROOT
# Idempotent: a sysroot that holds the stamp of the same package list is kept.
set -euo pipefail
SYSROOT=${1:?usage: sysroot.sh SYSROOT}
PACKAGES="libc6-dev libstdc++-12-dev libgcc-12-dev libhwy-dev libgtest-dev libopencv-core-dev
  libopencv-imgproc-dev libopencv-imgcodecs-dev libopencv-calib3d-dev libapriltag-dev libeigen3-dev
  libyaml-cpp-dev"
STAMP="$SYSROOT/.ravven-sysroot"
want=$(echo $PACKAGES)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
  echo "[arm] sysroot $SYSROOT is up to date"; exit 0
fi
APTDIR="$SYSROOT.apt"
mkdir -p "$APTDIR"/state/lists/partial "$APTDIR"/cache/archives/partial "$APTDIR"/etc/sources.list.d \
  "$APTDIR"/etc/preferences.d "$SYSROOT"
: > "$APTDIR"/state/status
cat > "$APTDIR"/etc/sources.list.d/debian.sources <<SRC
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm bookworm-updates
Components: main
Architectures: armhf
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: http://deb.debian.org/debian-security
Suites: bookworm-security
Components: main
Architectures: armhf
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
: > "$APTDIR"/etc/sources.list
# APT::Sandbox::User=root: the _apt user cannot read a state directory under /tmp owned by root
# on some hosts (gpgv / apt-key errors on update).
APT=(apt-get -q -o Dir::State="$APTDIR/state" -o Dir::State::status="$APTDIR/state/status"
  -o Dir::Cache="$APTDIR/cache" -o Dir::Etc::SourceList="$APTDIR/etc/sources.list"
  -o Dir::Etc::SourceParts="$APTDIR/etc/sources.list.d" -o Dir::Etc::Preferences="$APTDIR/etc/preferences"
  -o Dir::Etc::PreferencesParts="$APTDIR/etc/preferences.d" -o APT::Architecture=armhf
  -o APT::Architectures::=armhf -o APT::Sandbox::User=root -o Debug::NoLocking=1
  -o APT::Install-Recommends=false)
echo "[arm] apt-get update (armhf, own state in $APTDIR)"
"${APT[@]}" update > "$APTDIR/update.log" 2>&1 || { tail -20 "$APTDIR/update.log"; exit 1; }
echo "[arm] downloading the armhf packages and what they depend on"
"${APT[@]}" install -y --download-only $PACKAGES > "$APTDIR/download.log" 2>&1 \
  || { tail -30 "$APTDIR/download.log"; exit 1; }
n=0
for deb in "$APTDIR"/cache/archives/*.deb; do dpkg-deb -x "$deb" "$SYSROOT"; n=$((n + 1)); done
echo "[arm] unpacked $n packages into $SYSROOT"
# Absolute links (libfoo.so -> /lib/arm-linux-gnueabihf/libfoo.so.1) point into the host: make
# them relative to the sysroot.
find "$SYSROOT" -type l | while read -r link; do
  target=$(readlink "$link")
  case "$target" in
    /*) ln -sfn "$(realpath -m --relative-to="$(dirname "$link")" "$SYSROOT$target")" "$link" ;;
  esac
done
# What the packages' maintainer scripts would have done and dpkg-deb -x does not: the
# update-alternatives links of the reference BLAS / LAPACK that libopencv-core links to.
for lib in blas/libblas.so.3 lapack/liblapack.so.3; do
  dir="$SYSROOT/usr/lib/arm-linux-gnueabihf"
  [ -e "$dir/$lib" ] && ln -sfn "$lib" "$dir/$(basename "$lib")"
done
echo "$want" > "$STAMP"
du -sh "$SYSROOT" | sed 's/^/[arm] sysroot size /'
