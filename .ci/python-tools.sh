#!/usr/bin/env bash
# Installs the Python tools that the integration tests run on recorded flights (evo's
# evo_traj/evo_ape, rerun's CLI and SDK) into .venv at the repository root, and nowhere else.
#
# Idempotent: the venv is created only if it is missing, and pip runs only when a pinned
# package is missing or at another version. Versions verified with the tests:
#   evo 1.38.1 (reads MCAP through rosbags 0.11.9), rerun-sdk 0.36.3 (matches the rerun crate).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
python="${PYTHON:-python3}"
pins=("evo==1.38.1" "rosbags==0.11.9" "rerun-sdk==0.36.3")

if [ ! -x "$venv/bin/python" ]; then
    echo "python-tools: creating $venv"
    "$python" -m venv "$venv"
fi

installed_version() {
    "$venv/bin/python" -m pip show "$1" 2>/dev/null | awk '/^Version:/ { print $2 }'
}

missing=()
for pin in "${pins[@]}"; do
    name="${pin%%==*}"
    version="${pin##*==}"
    if [ "$(installed_version "$name")" != "$version" ]; then
        missing+=("$pin")
    fi
done

if [ "${#missing[@]}" -gt 0 ]; then
    echo "python-tools: installing ${missing[*]}"
    "$venv/bin/python" -m pip install --disable-pip-version-check "${pins[@]}"
else
    echo "python-tools: ${pins[*]} already installed in $venv"
fi

# The entry points the tests call, and the SDK module they import.
for tool in evo_traj evo_ape rerun; do
    [ -x "$venv/bin/$tool" ] || { echo "python-tools: $venv/bin/$tool is missing" >&2; exit 1; }
done
"$venv/bin/python" -c "import evo, rosbags, rerun.experimental"
"$venv/bin/rerun" --version
