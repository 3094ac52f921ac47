#!/usr/bin/env bash
# Fails if fpl-core depends (normal edges, any depth) on a GUI crate: the core must stay GUI-free.
set -euo pipefail
cd "$(dirname "$0")/.."
forbidden='^(egui|eframe|egui-wgpu|egui_plot|egui_kittest|wgpu|winit|rfd)$'
found=$(cargo tree -p fpl-core -e normal --prefix none --format '{p}' 2>/dev/null | awk '{print $1}' | sort -u | grep -E "$forbidden" || true)
if [[ -n "$found" ]]; then
  echo "check_core_deps: fpl-core depends on GUI crates: $found" >&2
  cargo tree -p fpl-core -e normal -i "$(echo "$found" | head -n1)" >&2 || true
  exit 1
fi
echo "check_core_deps: fpl-core has no GUI dependency"
