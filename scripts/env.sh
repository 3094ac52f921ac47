# Sourced by the other scripts: environment for building and for headless rendering.
# XDG_RUNTIME_DIR must be a 0700 folder, or winit/wgpu print noise on every start.
if [[ -z "${XDG_RUNTIME_DIR:-}" || ! -d "${XDG_RUNTIME_DIR:-}" ]]; then
  export XDG_RUNTIME_DIR="${TMPDIR:-/tmp}/fpl-xdg-$(id -u)"
  mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"
