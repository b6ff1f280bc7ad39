#!/usr/bin/env bash
# Debian packages that Python dependencies need at run time (open3d's library links libusb);
# with the argument `dev`, also what the tests need (chromium: the viewer test loads its page).
# Installs the missing ones when run as root with apt-get; otherwise says exactly what to install.
set -euo pipefail
packages=(libusb-1.0-0)
[ "${1:-}" = "dev" ] && packages+=(chromium)
missing=()
for package in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" || missing+=("$package")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
  echo "installing Debian packages: ${missing[*]}"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
else
  echo "missing Debian packages: ${missing[*]}; run: sudo apt-get install ${missing[*]}" >&2
  exit 1
fi
