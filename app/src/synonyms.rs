//! Synonym suggestions for typed axes: a worker thread (`fpl-synonyms`) embeds the typed text and
//! the vocabulary with MiniLM and names the closest known axis ("'quick' looks like 'speed'").

#[cfg(feature = "native")]
use std::collections::HashMap;
#[cfg(feature = "native")]
use std::sync::mpsc::{Receiver, Sender, channel};

#[cfg(feature = "native")]
use fpl_core::axes::{TextEncoder, cosine, guard_conflict, normalize};

/// Similarity from which a known axis is suggested instead of a new phrasing (MiniLM puts
/// "quickness"/"speed" at 0.55, "placed it softly"/"gentle placement" at 0.67, unrelated axes below 0.35).
pub const SUGGEST_THRESHOLD: f32 = 0.5;

/// The answer for one typed text.
#[derive(Clone, Debug, PartialEq)]
pub struct Suggestion {
    pub typed: String,
    /// The known axis it looks like, and the cosine similarity.
    pub known: Option<(String, f32)>,
}

#[cfg(feature = "native")]
struct Request {
    typed: String,
    vocabulary: Vec<String>,
}

/// Handle to the synonym thread; the encoder loads on the first request (native only: the web
/// build has no sentence encoder).
#[cfg(feature = "native")]
pub struct SynonymWorker {
    requests: Sender<Request>,
    replies: Receiver<Result<Suggestion, String>>,
}

#[cfg(feature = "native")]
impl SynonymWorker {
    /// Starts the thread; `ctx` is woken when an answer arrives.
    pub fn spawn(ctx: egui::Context) -> Self {
        let (requests, rx) = channel::<Request>();
        let (tx, replies) = channel();
        let _ = std::thread::Builder::new().name("fpl-synonyms".into()).spawn(move || {
            let mut encoder: Option<TextEncoder> = None;
            let mut cache: HashMap<String, Vec<f32>> = HashMap::new();
            for req in rx {
                let answer = answer(&mut encoder, &mut cache, &req);
                if tx.send(answer).is_err() {
                    break;
                }
                ctx.request_repaint();
            }
        });
        Self { requests, replies }
    }

    /// Asks which known axis `typed` looks like.
    pub fn ask(&self, typed: &str, vocabulary: Vec<String>) {
        let _ = self.requests.send(Request { typed: typed.to_owned(), vocabulary });
    }

    /// Answers that arrived since the last call.
    pub fn poll(&self) -> Vec<Result<Suggestion, String>> {
        self.replies.try_iter().collect()
    }
}

#[cfg(feature = "native")]
fn answer(
    encoder: &mut Option<TextEncoder>,
    cache: &mut HashMap<String, Vec<f32>>,
    req: &Request,
) -> Result<Suggestion, String> {
    let typed = normalize(&req.typed);
    let candidates: Vec<&String> = req.vocabulary.iter().filter(|v| **v != typed).collect();
    if candidates.is_empty() {
        return Ok(Suggestion { typed: req.typed.clone(), known: None });
    }
    if encoder.is_none() {
        *encoder = Some(TextEncoder::load_default().map_err(|e| format!("synonym suggestions are off: {e}"))?);
    }
    let Some(enc) = encoder.as_ref() else { return Err("synonym suggestions are off".into()) };
    let missing: Vec<&str> = std::iter::once(&typed)
        .chain(candidates.iter().copied())
        .filter(|t| !cache.contains_key(*t))
        .map(String::as_str)
        .collect();
    if !missing.is_empty() {
        let vecs = enc.embed(&missing).map_err(|e| format!("synonym suggestions: {e}"))?;
        for (t, v) in missing.iter().zip(vecs) {
            cache.insert((*t).to_owned(), v);
        }
    }
    let Some(q) = cache.get(&typed) else { return Ok(Suggestion { typed: req.typed.clone(), known: None }) };
    let best = candidates
        .iter()
        .filter(|c| guard_conflict(&typed, c).is_none())
        .filter_map(|c| cache.get(*c).map(|v| ((*c).clone(), cosine(q, v))))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|(_, s)| *s >= SUGGEST_THRESHOLD);
    Ok(Suggestion { typed: req.typed.clone(), known: best })
}
