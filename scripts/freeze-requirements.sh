#!/usr/bin/env bash
# Regenerate requirements.txt from the current .venv: every distribution pip installed,
# less the egg-info entries that the ROS wheels carry inside them (not on PyPI by that
# name), the project's own packages and sam2 (built by setup.sh against torch).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
site=$("$ROOT/.venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
eggs=$(ls -d "$site"/*.egg-info 2>/dev/null | xargs -r -n1 basename | sed -E 's/-[0-9].*//' | paste -sd'|')
"$ROOT/.venv/bin/python" -m pip freeze --disable-pip-version-check \
  | grep -v -E '^(salt[_-]|-e |sam2==)' | grep -v -i -E "^(${eggs:-__none__})==" > "$ROOT/requirements.txt"
