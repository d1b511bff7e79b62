#!/usr/bin/env bash
# Builds the salt ui front-end: npm ci (pinned by web/package-lock.json) + esbuild bundle into
# salt_ui/static/. Idempotent: skips npm ci when node_modules matches the lock file and skips the
# bundle when it is newer than every source. Needs node >= 18 and npm (registry only for npm ci).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
web="$here/web"
static="$here/salt_ui/static"

if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
    echo "salt_ui/build.sh: node and npm are needed (apt-get install -y nodejs npm)" >&2
    exit 1
fi

if [[ ! -f "$web/node_modules/.package-lock.json" || "$web/package-lock.json" -nt "$web/node_modules/.package-lock.json" ]]; then
    (cd "$web" && npm ci --no-audit --no-fund)
    touch "$web/node_modules/.package-lock.json"
fi

bundle="$static/app.js"
if [[ -f "$bundle" && -f "$static/index.html" && -f "$static/style.css" ]]; then
    newer="$(find "$web/src" "$web/index.html" "$web/style.css" "$web/build.mjs" "$web/package-lock.json" \
        -newer "$bundle" -print -quit)"
    if [[ -z "$newer" ]]; then
        echo "salt_ui/build.sh: bundle is up to date"
        exit 0
    fi
fi
(cd "$web" && node build.mjs)
