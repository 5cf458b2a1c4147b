#!/usr/bin/env bash
# The test suite (headless, EGL by default). Extra arguments go to pytest,
# e.g. `scripts/test.sh --backend osmesa tests/test_golden.py`.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/python -m pytest -q "$@"
