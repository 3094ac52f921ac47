//! The HTTP side of `fpl serve` (axum): the JSON API every annotator's page calls with its token
//! (`Authorization: Bearer TOKEN`), the pair bundles, and the web build's files.
//!
//! - `GET /api/next`: `{"pair": {"a", "b", "lease_s"}}`, the annotator's open pair or a new one;
//!   `{"pair": null}` when nothing is left for them.
//! - `GET /api/bundle?a=ID&b=ID`: the two episodes of the annotator's open pair as a bundle the
//!   web build opens, with the axis texts of every other stored pair (the shared vocabulary;
//!   their verdicts and annotators are left out).
//! - `GET /api/frame?episode=ID&camera=N&t=T`: frame `T` of camera `N` (default 0) of an
//!   imported episode of a pair the annotator was handed, as `image/jpeg` (at most
//!   [`crate::frames::SERVED_SIDE`] pixels on a side); a step past the end is the last frame.
//! - `POST /api/submit`: `{"submission", "a", "b", "started_unix_ms"?, "labels": [{"axis",
//!   "verdict": "A"|"B"|"Equal", "seconds", "marks"?}]}` for the annotator's open pair (or one
//!   handed to them whose lease ran out while nobody else took it); answered once the line is
//!   fsynced: `{"id", "repeated"}`
//!   (`repeated`: that submission id was stored before; nothing new written).
//! - `POST /api/undo` (`{"id"}`): retracts the annotator's pair `id` (the id a submit answered
//!   with); it becomes their open pair again. An `id` that is not their active pair (already
//!   undone) is a 409, so a repeated undo takes back nothing; a body without an id is a 400.
//!   A submission id that was stored and undone is not stored again (409).
//! - `GET /api/me`: the annotator's name and counts (pairs, labels, per axis).
//! - `GET /api/vocabulary`: every axis text in the store and how many annotators used it.
//!
//! Bad requests get a 4xx and `{"error": "..."}`, and write nothing. The token is checked before
//! a body is read; an API body over [`MAX_BODY_BYTES`] is a 413. A failure on the server's side
//! is a 500 whose message names no server path (the server's log has the details).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Extension, Path, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use fpl_core::data::{AxisLabel, PairRecord, StoreEntry, Verdict, now_unix_ms};
use serde::Deserialize;
use serde_json::json;

use super::Served;
use super::writer::Found;

/// The longest axis text accepted (characters).
pub const MAX_AXIS_CHARS: usize = 200;
/// The most axes one pair may carry.
pub const MAX_LABELS: usize = 32;

/// The largest request body the API reads (a submission of [`MAX_LABELS`] labels of
/// [`MAX_AXIS_CHARS`] characters with their marks is under 32 KiB); larger ones get a 413.
pub const MAX_BODY_BYTES: usize = 64 * 1024;

pub(super) fn router(s: Arc<Served>) -> Router {
    // The token is checked before any body is read (a layer in front of the handlers, whose body
    // extractor reads it), and no API body may exceed MAX_BODY_BYTES.
    let api = Router::new()
        .route("/api/next", get(next))
        .route("/api/bundle", get(bundle))
        .route("/api/frame", get(frame))
        .route("/api/submit", post(submit))
        .route("/api/undo", post(undo))
        .route("/api/me", get(me))
        .route("/api/vocabulary", get(vocabulary))
        .route_layer(middleware::from_fn_with_state(Arc::clone(&s), authenticate))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES));
    Router::new().merge(api).route("/", get(index)).route("/{file}", get(web_file)).with_state(s)
}

/// The annotator a request's token names (put in by [`authenticate`]).
#[derive(Clone)]
struct Who(String);

/// Refuses a request without a known token before its body is read; passes the annotator on.
async fn authenticate(State(s): State<Arc<Served>>, mut req: Request, next: Next) -> Response {
    match annotator(&s, req.headers()) {
        Ok(who) => {
            req.extensions_mut().insert(Who(who));
            next.run(req).await
        }
        Err(refused) => refused.into_response(),
    }
}

/// A refusal: its status and a sentence.
struct Refused(StatusCode, String);

impl IntoResponse for Refused {
    fn into_response(self) -> Response {
        (self.0, axum::Json(json!({ "error": self.1 }))).into_response()
    }
}

type Answer = Result<Response, Refused>;

fn bad(msg: impl Into<String>) -> Refused {
    Refused(StatusCode::BAD_REQUEST, msg.into())
}

#[allow(clippy::unnecessary_wraps, reason = "every handler ends with it")]
fn ok(v: serde_json::Value) -> Answer {
    Ok(axum::Json(v).into_response())
}

/// The annotator whose token the request carries.
fn annotator(s: &Served, headers: &HeaderMap) -> Result<String, Refused> {
    let token = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .ok_or_else(|| Refused(StatusCode::UNAUTHORIZED, "no token: send 'Authorization: Bearer TOKEN'".into()))?;
    s.annotators
        .name_of(token.trim())
        .map(str::to_owned)
        .ok_or_else(|| Refused(StatusCode::UNAUTHORIZED, "unknown token".into()))
}

fn lock(s: &Served) -> std::sync::MutexGuard<'_, super::assign::Assigner> {
    s.assign.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

async fn next(State(s): State<Arc<Served>>, Extension(Who(who)): Extension<Who>) -> Answer {
    let pair = lock(&s).next(&who, Instant::now());
    let lease_s = s.lease.as_secs();
    ok(json!({ "annotator": who, "pair": pair.map(|(a, b)| json!({ "a": a, "b": b, "lease_s": lease_s })) }))
}

#[derive(Deserialize)]
struct PairQuery {
    a: String,
    b: String,
}

async fn bundle(
    State(s): State<Arc<Served>>,
    Extension(Who(who)): Extension<Who>,
    Query(q): Query<PairQuery>,
) -> Answer {
    if !lock(&s).holds(&who, &q.a, &q.b, Instant::now()) {
        return Err(Refused(StatusCode::CONFLICT, format!("{} / {} is not your open pair (GET /api/next)", q.a, q.b)));
    }
    let key = fpl_core::oracle::sampler_key(&q.a, &q.b);
    // Every other stored pair's axis texts (the shared vocabulary), without its verdicts, times
    // or annotator: what others decided stays unseen, so overlapping labels stay independent.
    let others: Vec<StoreEntry> = s
        .store
        .active()
        .await
        .map_err(internal)?
        .into_iter()
        .filter(|p| fpl_core::oracle::sampler_key(&p.a, &p.b) != key)
        .map(|p| {
            let labels = p
                .labels
                .into_iter()
                .map(|l| AxisLabel { axis: l.axis, verdict: Verdict::Equal, seconds: 0.0, marks: Vec::new() })
                .collect();
            StoreEntry::Pair(PairRecord {
                id: p.id,
                annotator: "others".into(),
                a: p.a,
                b: p.b,
                started_unix_ms: 0,
                ended_unix_ms: 0,
                labels,
                submission: String::new(),
                content: Vec::new(),
            })
        })
        .collect();
    let served = Arc::clone(&s);
    let bytes = tokio::task::spawn_blocking(move || served.pair_bundle(&who, &q.a, &q.b, others))
        .await
        .map_err(|e| internal(e.to_string()))?
        .map_err(|e| internal(format!("{e:#}")))?;
    Ok(([(header::CONTENT_TYPE, "application/octet-stream")], bytes).into_response())
}

#[derive(Deserialize)]
struct FrameQuery {
    episode: String,
    #[serde(default)]
    camera: usize,
    t: usize,
}

async fn frame(
    State(s): State<Arc<Served>>,
    Extension(Who(who)): Extension<Who>,
    Query(q): Query<FrameQuery>,
) -> Answer {
    if !lock(&s).was_handed(&who, &q.episode) {
        return Err(Refused(StatusCode::FORBIDDEN, format!("episode {} is not in a pair you were handed", q.episode)));
    }
    let meta = s.project.episode_meta(&q.episode).ok_or_else(|| bad(format!("no episode {}", q.episode)))?;
    let cameras = meta.origin.as_ref().map_or(0, |o| o.cameras.len());
    if q.camera >= cameras {
        return Err(Refused(
            StatusCode::NOT_FOUND,
            format!("episode {} has {cameras} camera(s); there is no camera {}", q.episode, q.camera),
        ));
    }
    let bytes = s.frames.jpeg(&q.episode, q.camera, q.t).await.map_err(internal)?;
    Ok(([(header::CONTENT_TYPE, "image/jpeg"), (header::CACHE_CONTROL, "private, max-age=3600")], bytes)
        .into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(clippy::struct_field_names, reason = "the API's field names")]
struct Submission {
    submission: String,
    a: String,
    b: String,
    #[serde(default)]
    started_unix_ms: Option<u64>,
    labels: Vec<LabelIn>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelIn {
    axis: String,
    verdict: String,
    #[serde(default)]
    seconds: f32,
    /// Where it happened ({"side": "a"|"b", "step": N[, "end": M]}), at most
    /// [`fpl_core::data::Mark::MAX_PER_LABEL`].
    #[serde(default)]
    marks: Vec<fpl_core::data::Mark>,
}

async fn submit(State(s): State<Arc<Served>>, Extension(Who(who)): Extension<Who>, body: Bytes) -> Answer {
    let sub: Submission = serde_json::from_slice(&body).map_err(|e| bad(format!("not a submission: {e}")))?;
    let record = s.record(&who, sub)?;
    // On its own task: a client that hangs up cannot stop it between the store and the bookkeeping.
    tokio::spawn(async move { s.submit(&who, record).await }).await.map_err(|e| internal(e.to_string()))?
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UndoRequest {
    /// The pair to retract: its id from the submit answer.
    id: String,
}

async fn undo(State(s): State<Arc<Served>>, Extension(Who(who)): Extension<Who>, body: Bytes) -> Answer {
    // By id only: an undo without one took back an older pair on every repeat.
    let req: UndoRequest = serde_json::from_slice(&body)
        .map_err(|e| bad(format!("an undo names the pair: {{\"id\": \"p-...\"}} as a submit answered ({e})")))?;
    tokio::spawn(async move { s.undo(&who, Some(req.id)).await }).await.map_err(|e| internal(e.to_string()))?
}

async fn me(State(s): State<Arc<Served>>, Extension(Who(who)): Extension<Who>) -> Answer {
    let active = s.store.active().await.map_err(internal)?;
    let mine: Vec<&PairRecord> = active.iter().filter(|p| p.annotator == who).collect();
    let mut axes: BTreeMap<&str, usize> = BTreeMap::new();
    for l in mine.iter().flat_map(|p| &p.labels) {
        *axes.entry(l.axis.as_str()).or_default() += 1;
    }
    let labels: usize = axes.values().sum();
    ok(json!({ "annotator": who, "pairs": mine.len(), "labels": labels, "axes": axes }))
}

async fn vocabulary(State(s): State<Arc<Served>>, Extension(Who(_)): Extension<Who>) -> Answer {
    let active = s.store.active().await.map_err(internal)?;
    let mut by_axis: BTreeMap<String, BTreeSet<&str>> = BTreeMap::new();
    for p in &active {
        for l in &p.labels {
            by_axis.entry(fpl_core::axes::normalize(&l.axis)).or_default().insert(p.annotator.as_str());
        }
    }
    let axes: Vec<serde_json::Value> =
        by_axis.iter().map(|(axis, who)| json!({ "axis": axis, "annotators": who.len() })).collect();
    ok(json!({ "axes": axes }))
}

async fn index(State(s): State<Arc<Served>>) -> Answer {
    web(&s, "index.html").await
}

async fn web_file(State(s): State<Arc<Served>>, Path(file): Path<String>) -> Answer {
    web(&s, &file).await
}

/// A file of the web build (one path component; no hidden files).
async fn web(s: &Served, file: &str) -> Answer {
    let Some(dir) = &s.web else {
        return Err(Refused(
            StatusCode::NOT_FOUND,
            "the web build is not there: run scripts/build_web.sh, or start fpl serve with --web DIR".into(),
        ));
    };
    fpl_core::data::check_id("file", file).map_err(|e| Refused(StatusCode::NOT_FOUND, e.to_string()))?;
    let path = dir.join(file);
    let bytes =
        tokio::fs::read(&path).await.map_err(|_| Refused(StatusCode::NOT_FOUND, format!("no file '{file}'")))?;
    let kind = match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("js") => "text/javascript",
        Some("wasm") => "application/wasm",
        Some("json") => "application/json",
        _ => "application/octet-stream",
    };
    Ok(([(header::CONTENT_TYPE, kind)], bytes).into_response())
}

/// A failure on the server's side: the details (which may name server paths) go to the server's
/// log, the client gets a sentence without them.
fn internal(msg: impl std::fmt::Display) -> Refused {
    tracing::error!("fpl serve: {msg}");
    Refused(StatusCode::INTERNAL_SERVER_ERROR, "the server failed to answer this request; its log says why".into())
}

impl Served {
    /// Stores `record` if its annotator may label the pair now; one submission or undo at a
    /// time, so the check, the store and the assignment's bookkeeping never interleave.
    async fn submit(&self, who: &str, record: PairRecord) -> Answer {
        let _one = self.changes.lock().await;
        match self.store.find(&record.submission).await.map_err(internal)? {
            Found::Active(p) => {
                // A retry after a lost answer: stored before.
                lock(self).stored(who, &p.a, &p.b);
                return ok(json!({ "id": p.id, "repeated": true }));
            }
            Found::Undone(id) => {
                return Err(Refused(
                    StatusCode::CONFLICT,
                    format!("this submission was stored as {id} and undone: a new label needs a new submission id"),
                ));
            }
            Found::No => {}
        }
        if !lock(self).may_submit(who, &record.a, &record.b, Instant::now()) {
            return Err(Refused(
                StatusCode::CONFLICT,
                format!(
                    "{} / {} is not yours to label: you labelled it already, or someone else holds it",
                    record.a, record.b
                ),
            ));
        }
        let stored = self.store.append(record).await.map_err(internal)?;
        lock(self).stored(who, &stored.a, &stored.b);
        ok(json!({ "id": stored.id, "repeated": false }))
    }

    /// Retracts the annotator's pair `id` (or their newest); it becomes their open pair again.
    async fn undo(&self, who: &str, id: Option<String>) -> Answer {
        let _one = self.changes.lock().await;
        let undone = self.store.retract(who, id).await.map_err(|e| Refused(StatusCode::CONFLICT, e))?;
        if let Some(p) = &undone {
            lock(self).retracted(who, &p.a, &p.b, Instant::now());
        }
        ok(json!({ "undone": undone.map(|p| json!({ "id": p.id, "a": p.a, "b": p.b })) }))
    }

    /// The store record of a submission, checked: known episodes, a submission id, one to
    /// [`MAX_LABELS`] labels with axis texts of at most [`MAX_AXIS_CHARS`] and a known verdict.
    fn record(&self, who: &str, sub: Submission) -> Result<PairRecord, Refused> {
        let id_ok = !sub.submission.trim().is_empty() && sub.submission.len() <= 100;
        if !id_ok {
            return Err(bad("'submission' must be a client-made id of 1 to 100 characters"));
        }
        if sub.a == sub.b {
            return Err(bad("a pair needs two different episodes"));
        }
        for id in [&sub.a, &sub.b] {
            if self.project.episode_meta(id).is_none() {
                return Err(Refused(StatusCode::NOT_FOUND, format!("no episode '{id}' in the project")));
            }
        }
        let content = self.project.content_of(&sub.a, &sub.b);
        if sub.labels.is_empty() || sub.labels.len() > MAX_LABELS {
            return Err(bad(format!("a pair carries 1 to {MAX_LABELS} labels, not {}", sub.labels.len())));
        }
        let mut labels = Vec::with_capacity(sub.labels.len());
        for l in sub.labels {
            let axis = l.axis.trim();
            if axis.is_empty() || axis.chars().count() > MAX_AXIS_CHARS {
                return Err(bad(format!("an axis text must have 1 to {MAX_AXIS_CHARS} characters")));
            }
            let verdict = Verdict::parse(&l.verdict).ok_or_else(|| {
                bad(format!("verdict '{}' is not A, B or Equal", l.verdict.chars().take(20).collect::<String>()))
            })?;
            if !l.seconds.is_finite() || l.seconds < 0.0 {
                return Err(bad(format!("axis '{axis}': seconds must be a finite number >= 0")));
            }
            let max = fpl_core::data::Mark::MAX_PER_LABEL;
            if l.marks.len() > max {
                return Err(bad(format!("axis '{axis}': at most {max} marks, not {}", l.marks.len())));
            }
            for m in &l.marks {
                let ep = if m.side == fpl_core::data::Side::A { &sub.a } else { &sub.b };
                if let Some(problem) = m.problem(ep, self.project.episode_meta(ep).map_or(0, |e| e.len)) {
                    return Err(bad(format!("axis '{axis}': {problem}")));
                }
            }
            labels.push(AxisLabel { axis: axis.to_owned(), verdict, seconds: l.seconds, marks: l.marks });
        }
        let now = now_unix_ms();
        Ok(PairRecord {
            id: String::new(),
            annotator: who.to_owned(),
            a: sub.a,
            b: sub.b,
            started_unix_ms: sub.started_unix_ms.unwrap_or(now).min(now),
            ended_unix_ms: now,
            labels,
            // Ids are the client's own: two browsers may make the same one, so the store keys
            // them by annotator too.
            submission: format!("{who}:{}", sub.submission),
            content,
        })
    }

    /// The bundle of episodes `a` and `b` with the other stored pairs.
    fn pair_bundle(&self, who: &str, a: &str, b: &str, prefs: Vec<StoreEntry>) -> anyhow::Result<Vec<u8>> {
        let (Some(ma), Some(mb)) = (self.project.episode_meta(a), self.project.episode_meta(b)) else {
            anyhow::bail!("{a} / {b}: not two episodes of the project");
        };
        let metas = [ma.clone(), mb.clone()];
        let parts = crate::bundle::BundleParts {
            name: self.name.clone(),
            // A new id per handout: the page waits for it to change before it sends again.
            bundle_id: format!("{}-serve-{who}-{a}-{b}-{}", self.name, self.handouts.fetch_add(1, Ordering::Relaxed)),
            scene: self.scene.clone(),
            prefs,
            scores: None,
            model: None,
            // The page asks for each frame as it needs it (`GET /api/frame`).
            frames: false,
        };
        crate::bundle::write_bundle(&self.project, &metas, parts)
    }
}
