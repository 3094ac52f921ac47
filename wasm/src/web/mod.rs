//! The page's entry points (`wasm-bindgen` exports called by `index.html`) and the state they share
//! with the app: a bundle handed over by the page, and the status the page and its test read.

mod app;
mod frames;
mod storage;

use std::cell::RefCell;

use serde::Serialize;
use wasm_bindgen::prelude::*;

/// What the page and its browser test can read (`status_json`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Status {
    /// Frames drawn so far.
    pub frames: u64,
    /// `performance.now()` (ms since navigation start) when the first frame was drawn.
    pub first_frame_ms: Option<f64>,
    /// True once the 3D renderer is installed (a wgpu device on WebGL2 or WebGPU).
    pub renderer: bool,
    pub bundle: Option<String>,
    pub episodes: usize,
    pub view: String,
    /// The pair on screen (episode ids) and its axis rows (text, verdict, marks).
    pub pair: Option<(String, String)>,
    pub rows: Vec<(String, Option<String>, usize)>,
    /// Pairs annotated in this browser for the open bundle (active ones).
    pub pairs_here: usize,
    /// Pairs restored from browser storage when the bundle was opened.
    pub restored: usize,
    /// Axes with reward curves in the Inspect view.
    pub curve_axes: usize,
    /// The camera frame on screen for episode A and B; its pixels: `shown_frame(side)`.
    pub shown: [Option<Shown>; 2],
    pub error: Option<String>,
    pub note: Option<String>,
}

/// A camera frame on screen: (episode, camera, step, width, height).
pub type Shown = (String, usize, usize, usize, usize);

#[derive(Default)]
struct Shared {
    inbox: Option<fpl_app::bundle::Bundle>,
    ctx: Option<egui::Context>,
    status: Status,
    /// The preference file of the open bundle (store JSONL) and its download name.
    jsonl: String,
    download_name: String,
    /// A view the page asked for ("annotate" or "inspect").
    show: Option<String>,
    /// The annotator's name when the page talks to `fpl serve` (labels go there, not to a file).
    server: Option<String>,
    /// Their token, for the frame requests.
    token: Option<String>,
    /// The RGB bytes of the frames on screen (A, B).
    shown_rgb: [Vec<u8>; 2],
}

thread_local! {
    static SHARED: RefCell<Shared> = RefCell::new(Shared::default());
}

impl Shared {
    /// Asks the app for a frame (it draws only on input or request), once it runs.
    fn repaint(&self) {
        if let Some(ctx) = &self.ctx {
            ctx.request_repaint();
        }
    }
}

fn with_shared<R>(f: impl FnOnce(&mut Shared) -> R) -> R {
    SHARED.with(|s| f(&mut s.borrow_mut()))
}

fn performance_now() -> f64 {
    web_sys::window().and_then(|w| w.performance()).map_or(0.0, |p| p.now())
}

/// Starts the workbench in the canvas with id `canvas_id`.
#[wasm_bindgen]
pub async fn start(canvas_id: String) -> Result<(), JsValue> {
    eframe::WebLogger::init(log_level()).ok();
    let document = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let canvas = document
        .get_element_by_id(&canvas_id)
        .ok_or_else(|| format!("no element #{canvas_id}"))?
        .dyn_into::<web_sys::HtmlCanvasElement>()
        .map_err(|_| format!("#{canvas_id} is not a canvas"))?;
    let mut options = eframe::WebOptions::default();
    // WebGL2 only: headless and GPU-less browsers have it (through SwiftShader), WebGPU rarely.
    if let eframe::egui_wgpu::WgpuSetup::CreateNew(setup) = &mut options.wgpu_options.wgpu_setup {
        setup.instance_descriptor.backends = eframe::wgpu::Backends::GL;
    }
    eframe::WebRunner::new()
        .start(
            canvas,
            options,
            Box::new(|cc| {
                with_shared(|s| s.ctx = Some(cc.egui_ctx.clone()));
                Ok(Box::new(app::WebApp::new(cc)))
            }),
        )
        .await
}

fn log_level() -> log::LevelFilter {
    log::LevelFilter::Warn
}

/// Opens a bundle's bytes; returns a one-line summary, or the reason it is not a usable bundle
/// (also shown in the app).
#[wasm_bindgen]
pub fn open_bundle(bytes: &[u8]) -> Result<String, JsError> {
    match fpl_app::bundle::parse_bundle(bytes) {
        Ok(bundle) => {
            let m = &bundle.manifest;
            let summary = format!(
                "{}: {} episodes, {} stored pairs{}",
                m.name,
                m.episodes.len(),
                fpl_core::data::active_pairs(&m.prefs).len(),
                m.model.as_ref().map_or_else(String::new, |md| format!(", reward model {}", md.name))
            );
            with_shared(|s| {
                s.inbox = Some(bundle);
                s.status.error = None;
                s.repaint();
            });
            Ok(summary)
        }
        Err(e) => {
            with_shared(|s| {
                s.status.error = Some(e.clone());
                s.repaint();
            });
            Err(JsError::new(&e))
        }
    }
}

/// The app's status as JSON (see [`Status`]).
#[wasm_bindgen]
pub fn status_json() -> String {
    with_shared(|s| serde_json::to_string(&s.status).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}")))
}

/// The preference file of the open bundle: store JSONL of the pairs annotated here (and undos),
/// which `fpl prefs import --project DIR FILE` merges. Empty before anything was submitted.
#[wasm_bindgen]
pub fn preferences_jsonl() -> String {
    with_shared(|s| s.jsonl.clone())
}

/// The file name the page offers the preference file under.
#[wasm_bindgen]
pub fn download_name() -> String {
    with_shared(|s| if s.download_name.is_empty() { "preferences.jsonl".into() } else { s.download_name.clone() })
}

/// Switches to the view `name` ("annotate" or "inspect").
#[wasm_bindgen]
pub fn show_view(name: String) {
    with_shared(|s| {
        s.show = Some(name);
        s.repaint();
    });
}

/// Server mode (`fpl serve`): the page sends every submitted pair to the server as `annotator`,
/// so the app says that instead of offering a download; camera frames are fetched with `token`.
#[wasm_bindgen]
pub fn set_server_mode(annotator: String, token: String) {
    with_shared(|s| {
        s.server = Some(annotator);
        s.token = Some(token);
        s.repaint();
    });
}

/// The RGB bytes (row-major, 3 per pixel) of the camera frame on screen for episode A (`side`
/// 0) or B (1); its size and step are in the status's `shown`. Empty when none is shown.
#[wasm_bindgen]
pub fn shown_frame(side: usize) -> Vec<u8> {
    with_shared(|s| s.shown_rgb.get(side).cloned().unwrap_or_default())
}
