#!/usr/bin/env bash
# Open3D's Linux wheels link against libusb-1.0 (for RealSense support), which minimal systems lack; without it
# `import open3d` fails with "libusb-1.0.so.0: cannot open shared object file". Installs it on Debian/Ubuntu.
set -euo pipefail
if command -v apt-get >/dev/null; then
  SUDO=""; [ "$(id -u)" = "0" ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
  echo "[open3d-setup] installed libusb-1.0-0" >&2
else
  echo "[open3d-setup] import open3d failed: install libusb-1.0 with your system's package manager" \
       "(e.g. 'dnf install libusb1', 'brew install libusb'), then rerun make setup." >&2
  exit 1
fi
