#!/usr/bin/env bash
# Sets up everything camarray needs on a fresh Debian machine, idempotently:
#   * Debian's libllvm19 (Mitsuba's LLVM backend needs libLLVM >= 16; the image's 15 aborts) — when root + apt;
#   * a virtual environment at .venv/ with camarray installed (editable) and its test tools.
# Re-running is cheap: a stamp file records the pyproject.toml it installed.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ls /usr/lib/*/libLLVM.so.19* >/dev/null 2>&1 && ! ls /usr/lib/*/libLLVM-19.so >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "camarray setup: installing Debian's libllvm19 (for Mitsuba's LLVM backend)" >&2
    (apt-get install -y -qq libllvm19 >/dev/null 2>&1) || (apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq libllvm19 >/dev/null 2>&1) \
      || echo "camarray setup: could not install libllvm19; camarray will use the slower scalar_rgb variant" >&2
  else
    echo "camarray setup: no root/apt to install libllvm19; camarray will use the slower scalar_rgb variant" >&2
  fi
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.camarray-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "camarray setup: installing Python packages into .venv/" >&2
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
  if ! .venv/bin/python -m pip install -e '.[test]' > .venv/pip-install.log 2>&1; then
    tail -20 .venv/pip-install.log >&2
    echo "camarray setup: pip install failed (full log: .venv/pip-install.log)" >&2
    exit 1
  fi
  echo "$want" > "$stamp"
fi
