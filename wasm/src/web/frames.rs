//! The camera frames of `fpl serve`'s episodes, fetched one request at a time
//! (`GET /api/frame`, the annotator's token) as the episode view asks for them: the frame asked
//! for, then the next ones ahead of it, so that playing at the recording's rate finds each frame
//! already here. Each frame is kept (JPEG bytes) until the next pair's bundle opens.

use std::cell::RefCell;
use std::collections::HashMap;
use std::rc::Rc;

use fpl_app::frames::{Fetched, FrameFeed, decode_jpeg};
use wasm_bindgen::JsCast as _;
use wasm_bindgen_futures::JsFuture;

/// Frames asked for ahead of the one shown, and requests open at once.
const AHEAD: usize = 12;
const IN_FLIGHT: usize = 6;

type Key = (String, usize, usize);

enum Slot {
    Asked,
    Ready(Vec<u8>),
    Failed(String),
}

#[derive(Default)]
struct State {
    slots: HashMap<Key, Slot>,
    in_flight: usize,
}

/// The server's frames for one open pair.
pub struct ServerFrames {
    token: String,
    ctx: egui::Context,
    /// Each episode's last step (frames past it are the last frame).
    last: HashMap<String, usize>,
    state: Rc<RefCell<State>>,
}

impl ServerFrames {
    pub fn new(token: String, ctx: egui::Context, episodes: &[fpl_core::data::EpisodeMeta]) -> Self {
        let last = episodes.iter().map(|m| (m.id.clone(), m.len.saturating_sub(1))).collect();
        Self { token, ctx, last, state: Rc::default() }
    }

    /// Asks for `key` unless it was asked for already or enough requests are open.
    fn ask(&self, key: Key) {
        {
            let mut st = self.state.borrow_mut();
            if st.slots.contains_key(&key) || st.in_flight >= IN_FLIGHT {
                return;
            }
            st.slots.insert(key.clone(), Slot::Asked);
            st.in_flight += 1;
        }
        let (state, ctx) = (Rc::clone(&self.state), self.ctx.clone());
        let url = format!("/api/frame?episode={}&camera={}&t={}", js_sys::encode_uri_component(&key.0), key.1, key.2);
        let token = self.token.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let slot = match fetch(&url, &token).await {
                Ok(bytes) => Slot::Ready(bytes),
                Err(e) => Slot::Failed(format!("frame {} of episode {}: {e}", key.2, key.0)),
            };
            let mut st = state.borrow_mut();
            st.in_flight -= 1;
            st.slots.insert(key, slot);
            drop(st);
            ctx.request_repaint();
        });
    }
}

impl FrameFeed for ServerFrames {
    fn frame(&self, episode: &str, camera: usize, t: usize) -> Fetched {
        let last = self.last.get(episode).copied().unwrap_or(0);
        let t = t.min(last);
        for ahead in t..=(t + AHEAD).min(last) {
            self.ask((episode.to_owned(), camera, ahead));
        }
        match self.state.borrow().slots.get(&(episode.to_owned(), camera, t)) {
            Some(Slot::Ready(bytes)) => match decode_jpeg(bytes) {
                Ok(img) => Fetched::Ready(img),
                Err(e) => Fetched::Failed(e),
            },
            Some(Slot::Failed(e)) => Fetched::Failed(e.clone()),
            Some(Slot::Asked) | None => Fetched::Waiting,
        }
    }
}

/// GET `url` with the token; the body, or the server's error sentence.
async fn fetch(url: &str, token: &str) -> Result<Vec<u8>, String> {
    let js = |e: wasm_bindgen::JsValue| format!("{e:?}");
    let init = web_sys::RequestInit::new();
    init.set_method("GET");
    let headers = web_sys::Headers::new().map_err(js)?;
    headers.set("Authorization", &format!("Bearer {token}")).map_err(js)?;
    init.set_headers(&headers);
    let request = web_sys::Request::new_with_str_and_init(url, &init).map_err(js)?;
    let window = web_sys::window().ok_or("no window")?;
    let response: web_sys::Response =
        JsFuture::from(window.fetch_with_request(&request)).await.map_err(js)?.dyn_into().map_err(js)?;
    let body = JsFuture::from(response.array_buffer().map_err(js)?).await.map_err(js)?;
    let bytes = js_sys::Uint8Array::new(&body).to_vec();
    if !response.ok() {
        let said = serde_json::from_slice::<serde_json::Value>(&bytes)
            .ok()
            .and_then(|v| v["error"].as_str().map(str::to_owned))
            .unwrap_or_default();
        return Err(format!("HTTP {} {said}", response.status()));
    }
    Ok(bytes)
}
