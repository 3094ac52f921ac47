# Sourced by the other scripts: environment for building and for headless rendering.
# XDG_RUNTIME_DIR must be a 0700 folder, or winit/wgpu print noise on every start.
if [[ -z "${XDG_RUNTIME_DIR:-}" || ! -d "${XDG_RUNTIME_DIR:-}" ]]; then
  export XDG_RUNTIME_DIR="${TMPDIR:-/tmp}/fpl-xdg-$(id -u)"
  mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

# lint_while_building: the workspace's own crates are compiled by clippy-driver with -D warnings
# (cargo's RUSTC_WORKSPACE_WRAPPER, the mechanism `cargo clippy` itself uses, and its CLIPPY_ARGS
# encoding), so one `cargo test` both lints and builds, and dependencies are compiled once, not a
# second time in check mode for clippy. Dependencies are never linted (clippy-driver sees
# `--cap-lints`), and their artifacts are the same as a plain build's.
lint_while_building() {
  local driver
  driver=$(rustup which clippy-driver 2>/dev/null) \
    || { echo "env.sh: clippy-driver not found (scripts/setup.sh installs the clippy component)" >&2; return 1; }
  export RUSTC_WORKSPACE_WRAPPER="$driver"
  export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
}
