//! Work off the UI thread: a named thread on native, run at once on the web (one thread there;
//! what the web build loads is already in memory).

use poll_promise::Promise;

/// Runs `work` on a thread named `name` (native) or right away (wasm32); `ctx` is woken when done.
pub fn spawn<T: Send + 'static>(
    name: &str,
    ctx: &egui::Context,
    work: impl FnOnce() -> Result<T, String> + Send + 'static,
) -> Promise<Result<T, String>> {
    let ctx = ctx.clone();
    let run = move || {
        let out = work();
        ctx.request_repaint();
        out
    };
    #[cfg(not(target_arch = "wasm32"))]
    {
        Promise::spawn_thread(name, run)
    }
    #[cfg(target_arch = "wasm32")]
    {
        let _ = name;
        Promise::from_ready(run())
    }
}
