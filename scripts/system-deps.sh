#!/usr/bin/env bash
# The system packages the test suite needs, installed with apt-get where they are missing.
#
#   bash scripts/system-deps.sh            the test suite's packages (the README's test command)
#   bash scripts/system-deps.sh firmware   also the AVR toolchain and simavr (make -C firmware test)
#
# Nothing is installed when everything is present; sudo is used only when not root. On a
# machine without apt-get it prints what is missing and exits 0: the tests that need a
# missing package are then skipped with its name (under CI they fail instead).
set -euo pipefail

# libportaudio2, libasound2-plugins, alsa-utils: audio capture through PortAudio and ALSA
# (tests/test_capture.py); libsndfile1: WAV/FLAC; hydrogen-drumkits: recorded snare hits
# for the onset tests on real recordings; make: the docs' firmware commands are dry-run.
packages=(libportaudio2 libsndfile1 libasound2-plugins alsa-utils hydrogen-drumkits make)
if [[ "${1:-}" == "firmware" ]]; then
    packages+=(g++ gcc-avr avr-libc arduino-core-avr libsimavr-dev libelf-dev)
fi

missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done
if [[ ${#missing[@]} -eq 0 ]]; then
    echo "system packages: all present (${packages[*]})"
    exit 0
fi
if ! command -v apt-get >/dev/null; then
    echo "system packages missing: ${missing[*]} (no apt-get here: install them with your package" \
         "manager; the tests that need them are skipped)" >&2
    exit 0
fi
sudo=()
if [[ $(id -u) -ne 0 ]]; then
    if ! command -v sudo >/dev/null; then
        echo "system packages missing: ${missing[*]}; run this as root or install sudo" >&2
        exit 1
    fi
    sudo=(sudo)
fi
echo "system packages: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo[@]}" apt-get update -qq
"${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "system packages: installed ${missing[*]}"
