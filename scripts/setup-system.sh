#!/usr/bin/env bash
# Installs the Debian packages fxval needs, only those that are missing:
#   libllvm19       Dr.Jit's LLVM backend (Debian's LLVM 15/16 abort inside Dr.Jit; see ENVIRONMENT.md)
#   libegl1 libegl-mesa0 libgl1-mesa-dri   headless OpenGL (EGL + Mesa llvmpipe) for moderngl
#   chromium        the browser the report's tests drive through Playwright (no browser is downloaded)
# Quiet on success. Exits 2 with one line naming the packages if it cannot install them.
set -euo pipefail

PACKAGES=(libllvm19 libegl1 libegl-mesa0 libgl1-mesa-dri chromium)

missing=()
for pkg in "${PACKAGES[@]}"; do
    if ! dpkg -s "$pkg" >/dev/null 2>&1; then
        missing+=("$pkg")
    fi
done

if [ ${#missing[@]} -eq 0 ]; then
    echo "system packages: ok"
    exit 0
fi

cannot() {
    echo "fxval: missing system packages ${missing[*]} and cannot install them (${1}); run as root: apt-get install ${missing[*]}" >&2
    exit 2
}

if ! command -v apt-get >/dev/null 2>&1; then
    cannot "no apt-get"
fi

if [ "$(id -u)" -eq 0 ]; then
    SUDO=()
elif command -v sudo >/dev/null 2>&1; then
    SUDO=(sudo)
else
    cannot "not root and no sudo"
fi

log=$(mktemp)
trap 'rm -f "$log"' EXIT
if ! "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -qq >"$log" 2>&1 \
    || ! "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq --no-install-recommends "${missing[@]}" >>"$log" 2>&1; then
    tail -n 20 "$log" >&2
    cannot "apt-get failed"
fi

for pkg in "${missing[@]}"; do
    dpkg -s "$pkg" >/dev/null 2>&1 || cannot "$pkg still missing after apt-get"
done
echo "system packages: ok"
