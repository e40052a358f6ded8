#!/usr/bin/env bash
# CPU Vulkan for ManiSkill/SAPIEN on machines without a GPU driver: Mesa's lavapipe from Debian
# bookworm-backports (bookworm's own Mesa 22.3 lacks VK_KHR_external_semaphore_fd), unpacked into a
# project-local folder. Nothing system-wide changes: apt runs with a private state folder and only
# downloads. Writes <dest>/lvp_icd.json; point VK_ICD_FILENAMES at it (the code does this itself).
set -euo pipefail
dest=${1:-.vulkan}
if [ -f "$dest/lvp_icd.json" ]; then exit 0; fi
if [ -e /usr/share/vulkan/icd.d/nvidia_icd.json ] && [ -z "${MAGIC_FORCE_LAVAPIPE:-}" ]; then
    echo "a GPU Vulkan driver is installed; skipping lavapipe"; exit 0
fi
command -v apt-get >/dev/null || { echo "error: apt-get not found; install a Vulkan driver (e.g. mesa-vulkan-drivers >= 23) yourself" >&2; exit 1; }
mirror=$(grep -rhoE 'https?://[^ ]+/debian/?( |$)' /etc/apt/sources.list /etc/apt/sources.list.d/ 2>/dev/null | head -n1 | tr -d ' ' || true)
mirror=${mirror:-http://deb.debian.org/debian}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp"/state/lists/partial "$tmp"/cache/archives/partial "$tmp"/etc/sources.list.d "$tmp"/etc/preferences.d "$tmp"/debs
echo "deb $mirror bookworm-backports main" > "$tmp/etc/sources.list"
opts=(-o Dir::State="$tmp/state" -o Dir::State::Lists="$tmp/state/lists" -o Dir::Cache="$tmp/cache"
      -o Dir::Etc::SourceList="$tmp/etc/sources.list" -o Dir::Etc::SourceParts="$tmp/etc/sources.list.d"
      -o Dir::Etc::PreferencesParts="$tmp/etc/preferences.d" -o Debug::NoLocking=1)
apt-get "${opts[@]}" update -qq
(cd "$tmp/debs" && apt-get "${opts[@]}" download mesa-vulkan-drivers)
staging="$dest.partial"
rm -rf "$staging" && mkdir -p "$staging"
dpkg -x "$tmp"/debs/mesa-vulkan-drivers_*.deb "$staging"
lib=$(find "$staging" -name libvulkan_lvp.so | head -n1)
[ -n "$lib" ] || { echo "error: libvulkan_lvp.so not in the downloaded package" >&2; exit 1; }
final_lib="$(cd "$(dirname "$dest")" && pwd)/$(basename "$dest")/${lib#"$staging"/}"
cat > "$staging/lvp_icd.json" <<JSON
{"file_format_version": "1.0.0", "ICD": {"library_path": "$final_lib", "api_version": "1.3.0"}}
JSON
rm -rf "$dest" && mv "$staging" "$dest"
echo "lavapipe installed in $dest"
