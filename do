#!/usr/bin/env bash
# The README's two commands:  ./do main   (the main job)   and   ./do test   (the tests);
# ./do lock refreshes the lock. Every install comes from the committed lock (uv.lock, and
# .ci/uv-requirements.txt for uv itself): nothing resolves differently than it says.
set -euo pipefail
cd "$(dirname "$0")"
here=$(pwd)
venv="$here/.venv"
tools="$here/.venv-uv"          # uv itself, at the version the lock was made with
uv="$tools/bin/uv"
stamp="$venv/.armcosim-installed"
export UV_PYTHON_DOWNLOADS=never  # the machine's Python >= 3.11, never a downloaded one
export UV_NO_PROGRESS=1

# One line per step; the step's own output only when it fails.
step() {
  local what=$1
  shift
  local log
  log=$(mktemp)
  printf '%s ... ' "$what" >&2
  if "$@" >"$log" 2>&1; then
    echo "ok" >&2
    rm -f "$log"
  else
    local rc=$?
    echo "failed (exit $rc):" >&2
    cat "$log" >&2
    rm -f "$log"
    exit "$rc"
  fi
}

python_cmd() {
  for py in "${PYTHON:-}" python3 python; do
    if [ -n "$py" ] && command -v "$py" >/dev/null 2>&1 &&
      "$py" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
      echo "$py"
      return
    fi
  done
  echo "./do: needs Python >= 3.11 on the PATH (or PYTHON=/path/to/python3)" >&2
  exit 2
}

install_uv() {
  local py
  py=$(python_cmd)
  rm -rf "$tools"
  "$py" -m venv "$tools"
  "$tools/bin/python" -m pip install --quiet --disable-pip-version-check --no-input \
    --require-hashes --no-deps -r .ci/uv-requirements.txt
}

ensure_uv() {
  local want
  want=$(sha256sum .ci/uv-requirements.txt | cut -d' ' -f1)
  if [ ! -x "$uv" ] || [ "$(cat "$tools/.stamp" 2>/dev/null)" != "$want" ]; then
    step "installing uv from .ci/uv-requirements.txt" install_uv
    echo "$want" > "$tools/.stamp"
  fi
}

# $1: "main" (the product) or "test" (plus the test extra: pytest, ruff, mypy, ...)
ensure_venv() {
  local extras=() want
  [ "$1" = test ] && extras=(--extra test)
  want="$1 $(cat pyproject.toml uv.lock .ci/uv-requirements.txt | sha256sum | cut -d' ' -f1)"
  # A test environment also serves main; main's serves only main.
  if [ -x "$venv/bin/python" ] && [ -f "$stamp" ]; then
    local have
    have=$(cat "$stamp")
    if [ "$have" = "$want" ] || { [ "$1" = main ] && [ "$have" = "test ${want#main }" ]; }; then
      return
    fi
  fi
  ensure_uv
  step "installing .venv from uv.lock${extras:+ (with the test extra)}" \
    "$uv" sync --frozen --python "$(python_cmd)" "${extras[@]}"
  echo "$want" > "$stamp"
}

# mypy cannot follow setuptools' package-dir mapping; give it the installed layout.
link_typecheck() {
  mkdir -p build/typecheck/armcosim
  ln -sfn ../../../models build/typecheck/armcosim/models
  ln -sfn ../../../gateway build/typecheck/armcosim/gateway
}

case "${1:-}" in
  main)
    ensure_venv main
    shift
    exec "$venv/bin/armcosim" demo "$@"
    ;;
  test)
    ensure_venv test
    shift
    step "ruff" "$venv/bin/ruff" check .
    link_typecheck
    step "mypy" "$venv/bin/mypy"
    exec "$venv/bin/python" -m pytest "$@"
    ;;
  lock)
    # Re-resolve every package (runtime, test, lint, type check, build backend) to the
    # newest versions pyproject.toml allows, and uv itself to the version pinned there.
    ensure_uv
    shift
    "$uv" lock --upgrade --python "$(python_cmd)" "$@"
    uv_version=$("$(python_cmd)" -c 'import tomllib; print(tomllib.load(open("pyproject.toml", "rb"))["tool"]["uv"]["required-version"].removeprefix("=="))')
    {
      echo "# uv itself, with the hashes of every wheel it publishes: ./do installs it with"
      echo "# pip --require-hashes. Written by ./do lock from [tool.uv] required-version."
      echo "uv==$uv_version" | "$uv" pip compile - --universal --generate-hashes --no-header \
        --python-version 3.11 2>/dev/null
    } > .ci/uv-requirements.txt.new
    if ! grep -q "^uv==$uv_version" .ci/uv-requirements.txt.new ||
      ! grep -q -- "--hash=sha256:" .ci/uv-requirements.txt.new; then
      echo "./do lock: could not pin uv==$uv_version with hashes" >&2
      exit 1
    fi
    mv .ci/uv-requirements.txt.new .ci/uv-requirements.txt
    echo "uv.lock refreshed: review the diff, run ./do test, commit both files" >&2
    ;;
  *)
    echo "usage: ./do main [demo options] | ./do test [pytest args] | ./do lock" >&2
    exit 2
    ;;
esac
