#!/usr/bin/env bash
# Installs the system packages ctrvs needs on Debian/Ubuntu (OpenCV with
# contrib, clang for the OpenCV bindings, fonts for plots, tmux and mosh for
# the console's terminal tests, ffmpeg to send the live stream the camera
# tests read).
# Safe to run again: it installs only what is missing.
set -euo pipefail

packages=(libopencv-dev libopencv-contrib-dev clang libclang-dev pkg-config
          libfontconfig1-dev libfreetype-dev fonts-dejavu-core tmux mosh ffmpeg
          ca-certificates)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=""
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd="sudo"; fi
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: system packages present"
fi

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found; install Rust (https://rustup.rs) and run this again" >&2
  exit 1
fi
