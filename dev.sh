#!/usr/bin/env bash
# One entry point for a fresh machine: sets up what is missing, then runs the job.
#   ./dev.sh demo   the main job on the embedded default with mock devices
#   ./dev.sh test   the test suite (what CI runs)
set -euo pipefail
cd "$(dirname "$0")"

apt_packages=(libegl1 libegl-mesa0 libgl1-mesa-dri xvfb xauth)
missing=()
for p in "${apt_packages[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "installing system packages: ${missing[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
stamp=.venv/.installed-$(sha1sum pyproject.toml | cut -c1-12)
if [ ! -f "$stamp" ]; then
    .venv/bin/pip install -q --upgrade pip
    .venv/bin/pip install -q -e '.[test]'
    rm -f .venv/.installed-*; touch "$stamp"
fi

case "${1:-}" in
    demo) shift; exec .venv/bin/interact demo "$@" ;;
    test) shift; .venv/bin/ruff check . && exec .venv/bin/python -m pytest "$@" ;;
    *) echo "usage: ./dev.sh demo|test [args...]" >&2; exit 2 ;;
esac
