#!/usr/bin/env bash
# The README's test command: setup if needed, then every check and test of the workspace.
# UPDATE_SNAPSHOTS=true scripts/test.sh rewrites the screenshots that differ.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec scripts/check.sh
