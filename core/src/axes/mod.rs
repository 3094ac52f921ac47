//! Axes: the free-text names annotators give to what they judge ("speed", "right peg"), and the
//! frozen sentence encoder that embeds them.

#[cfg(feature = "encoder")]
mod bert;
#[cfg(feature = "encoder")]
mod encoder;
mod events;
mod group;
mod vocab;

#[cfg(feature = "encoder")]
pub use encoder::TextEncoder;
pub use events::{EventMatch, OBJECTS, matching_event};
pub use group::{DEFAULT_THRESHOLD, Group, guard_conflict, suggest_groups, words};
pub use vocab::{EmbeddingCache, PolicyAxes, normalize, vocabulary};

/// Size of the sentence embeddings (all-MiniLM-L6-v2).
pub const EMBED_DIM: usize = 384;

/// Cosine similarity of two vectors of the same length (0 when either is all zeros).
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb: f32 = b.iter().map(|x| x * x).sum::<f32>().sqrt();
    if na == 0.0 || nb == 0.0 { 0.0 } else { dot / (na * nb) }
}
