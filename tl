#!/usr/bin/env bash
# Bootstrap-and-run: creates .venv (Python 3.11+) with the project and its test and docs extras (the docs site is tested too)
# on first use (again whenever pyproject.toml changes), then runs the command in it.
#   ./tl                        the usage of taichi-launch
#   ./tl test [pytest args]     run the test suite
#   ./tl campaign [args]        any taichi-launch subcommand (campaign, simulate, report, ...)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv="${TL_VENV:-$here/.venv}"
stamp="$venv/.installed-$(sha1sum "$here/pyproject.toml" | cut -c1-12)"
if [ ! -f "$stamp" ]; then
    echo "tl: installing taichi-launch into $venv (first run only)..." >&2
    python3 -m venv "$venv"
    "$venv/bin/python" -m pip install -q --upgrade pip
    "$venv/bin/python" -m pip install -q -e "$here[test,docs]"
    touch "$stamp"
fi
case "${1:-}" in
    "") exec "$venv/bin/taichi-launch" ;;        # no command: the usage, exit 0
    test) shift; cd "$here" && exec "$venv/bin/python" -m pytest -q "$@" ;;
    *) exec "$venv/bin/taichi-launch" "$@" ;;
esac
