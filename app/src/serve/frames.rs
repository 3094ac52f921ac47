//! The frames `GET /api/frame` answers with: one camera frame of one episode, decoded by the one
//! native decoder (`fpl_core::dataset::frames`) and sent as JPEG. A few decoding threads each own
//! the sources of the episodes that fall to them (a source stays on its thread: FFmpeg's
//! scaler may not move between threads); a source remembers the frames it decoded last, so
//! playing forward decodes each frame once. The JPEGs made are kept within a byte limit; two
//! annotators on one episode share both.

use std::collections::{HashMap, VecDeque};
use std::sync::mpsc::{Sender, channel};
use std::sync::{Arc, Mutex, PoisonError};

use axum::body::Bytes;
use fpl_core::data::EpisodeMeta;
use fpl_core::dataset::frames::FrameSource;

/// Decoding threads, and the sources each keeps open (the least recently used is closed).
const THREADS: usize = 4;
const SOURCES_PER_THREAD: usize = 8;
/// Bytes of JPEG frames kept.
const CACHE_BYTES: usize = 64 << 20;

type Key = (String, usize);
type Reply = tokio::sync::oneshot::Sender<Result<Bytes, String>>;

/// The decoding threads and the frames made so far.
pub struct FrameServer {
    threads: Vec<Mutex<Sender<(Key, usize, Reply)>>>,
    jpegs: Arc<Mutex<Jpegs>>,
}

#[derive(Default)]
struct Jpegs {
    by_frame: HashMap<(Key, usize), Bytes>,
    order: VecDeque<(Key, usize)>,
    bytes: usize,
}

impl FrameServer {
    /// Starts the decoding threads for the project's `episodes`.
    pub fn start(episodes: &[EpisodeMeta]) -> anyhow::Result<Self> {
        let episodes: Arc<HashMap<String, EpisodeMeta>> =
            Arc::new(episodes.iter().map(|m| (m.id.clone(), m.clone())).collect());
        let jpegs = Arc::new(Mutex::new(Jpegs::default()));
        let mut threads = Vec::new();
        for i in 0..THREADS {
            let (tx, rx) = channel::<(Key, usize, Reply)>();
            let (episodes, jpegs) = (Arc::clone(&episodes), Arc::clone(&jpegs));
            std::thread::Builder::new().name(format!("fpl-frames-{i}")).spawn(move || {
                let mut open: VecDeque<(Key, FrameSource)> = VecDeque::new();
                for (key, t, reply) in rx {
                    // Asked for twice before it was made (two annotators, the page's read-ahead).
                    if let Some(b) = lock(&jpegs).by_frame.get(&(key.clone(), t)) {
                        let _ = reply.send(Ok(b.clone()));
                        continue;
                    }
                    let jpeg = encode(&episodes, &mut open, &key, t).map_err(|e| format!("{e:#}"));
                    if let Ok(b) = &jpeg {
                        keep(&jpegs, (key, t), b.clone());
                    }
                    let _ = reply.send(jpeg);
                }
            })?;
            threads.push(Mutex::new(tx));
        }
        Ok(Self { threads, jpegs })
    }

    /// Frame `t` of camera `camera` of `episode` as JPEG. The error is for the server's log (it
    /// may name files).
    pub async fn jpeg(&self, episode: &str, camera: usize, t: usize) -> Result<Bytes, String> {
        let key = (episode.to_owned(), camera);
        if let Some(b) = lock(&self.jpegs).by_frame.get(&(key.clone(), t)) {
            return Ok(b.clone());
        }
        // One episode's camera always goes to the same thread, where its source is open.
        let mut h = std::hash::DefaultHasher::new();
        std::hash::Hash::hash(&key, &mut h);
        let n = std::hash::Hasher::finish(&h) as usize % self.threads.len();
        let (tx, rx) = tokio::sync::oneshot::channel();
        lock(&self.threads[n]).send((key, t, tx)).map_err(|_| "the frame decoding thread stopped".to_owned())?;
        rx.await.map_err(|_| "the frame decoding thread stopped".to_owned())?
    }
}

/// Frame `t` of `key`, its source opened first if it is not.
fn encode(
    episodes: &HashMap<String, EpisodeMeta>,
    open: &mut VecDeque<(Key, FrameSource)>,
    key: &Key,
    t: usize,
) -> anyhow::Result<Bytes> {
    let i = if let Some(i) = open.iter().position(|(k, _)| k == key) {
        i
    } else {
        let meta = episodes.get(&key.0).ok_or_else(|| anyhow::anyhow!("no episode {}", key.0))?;
        let origin = meta.origin.as_ref().ok_or_else(|| anyhow::anyhow!("episode {} has no camera", key.0))?;
        let camera =
            origin.cameras.get(key.1).ok_or_else(|| anyhow::anyhow!("episode {}: no camera {}", key.0, key.1))?;
        let source = FrameSource::open(origin, camera, meta.len)?;
        if open.len() >= SOURCES_PER_THREAD {
            open.pop_front();
        }
        open.push_back((key.clone(), source));
        open.len() - 1
    };
    let frame = open[i].1.frame(t)?;
    // Most recently used last.
    if let Some(entry) = open.remove(i) {
        open.push_back(entry);
    }
    Ok(Bytes::from(frame.to_jpeg(crate::frames::SERVED_SIDE, crate::frames::SERVED_QUALITY)?))
}

/// Keeps `jpeg` as `frame`, dropping the oldest past [`CACHE_BYTES`].
fn keep(jpegs: &Mutex<Jpegs>, frame: (Key, usize), jpeg: Bytes) {
    let mut c = lock(jpegs);
    let n = jpeg.len();
    if c.by_frame.insert(frame.clone(), jpeg).is_none() {
        c.bytes += n;
        c.order.push_back(frame);
    }
    while c.bytes > CACHE_BYTES {
        let Some(old) = c.order.pop_front() else { break };
        if let Some(b) = c.by_frame.remove(&old) {
            c.bytes -= b.len();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}
