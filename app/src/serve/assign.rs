//! Which pair each annotator of `fpl serve` gets: never a pair twice to one person, a pair to a
//! second person only while it has fewer than `overlap` labels (counting open leases), a lease
//! that runs out puts its pair back in the pool, and new pairs most-uncertain first once the
//! project has reward scores. No I/O: the server keeps one behind a lock.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::time::{Duration, Instant};

use fpl_core::data::PairRecord;
use fpl_core::oracle::{PairSampler, UncertaintySampler, UniformSampler, sampler_key};

use crate::annotate::session::uncertainty;

type Key = (String, String);

/// A pair handed to an annotator, open until `until`.
#[derive(Clone, Debug)]
struct Lease {
    a: String,
    b: String,
    until: Instant,
}

/// The assignment state of one served project.
pub struct Assigner {
    pool: Vec<String>,
    overlap: usize,
    lease: Duration,
    /// Unordered pair -> the annotators with an active label on it.
    labelled: BTreeMap<Key, Vec<String>>,
    /// Pairs each annotator has labelled or been handed.
    seen: HashMap<String, HashSet<Key>>,
    /// The open pair of each annotator.
    leases: HashMap<String, Lease>,
    scores: Option<BTreeMap<String, Vec<f32>>>,
    uniform: UniformSampler,
    seed: u64,
}

impl Assigner {
    /// Assignment over the episodes `pool` with the store's active pairs `active`; `scores`
    /// (standardised reward scores per episode) turn on most-uncertain-first.
    pub fn new(
        pool: Vec<String>,
        active: &[PairRecord],
        overlap: usize,
        lease: Duration,
        scores: Option<BTreeMap<String, Vec<f32>>>,
        seed: u64,
    ) -> Self {
        let mut s = Self {
            pool,
            overlap: overlap.max(1),
            lease,
            labelled: BTreeMap::new(),
            seen: HashMap::new(),
            leases: HashMap::new(),
            scores,
            uniform: UniformSampler::new(seed),
            seed,
        };
        // Pairs of episodes the project no longer has are not handed out again.
        let known: HashSet<&str> = s.pool.iter().map(String::as_str).collect();
        let stored: Vec<&PairRecord> =
            active.iter().filter(|p| known.contains(p.a.as_str()) && known.contains(p.b.as_str())).collect();
        for p in stored {
            s.stored(&p.annotator, &p.a, &p.b);
        }
        s
    }

    /// The pair `annotator` should label now (their open one, renewed, if they have one), or
    /// None when nothing is left for them.
    pub fn next(&mut self, annotator: &str, now: Instant) -> Option<(String, String)> {
        self.expire(now);
        if let Some(l) = self.leases.get_mut(annotator) {
            l.until = now + self.lease;
            return Some((l.a.clone(), l.b.clone()));
        }
        let (a, b) = self.second_opinion(annotator).or_else(|| self.fresh(annotator))?;
        self.seen.entry(annotator.to_owned()).or_default().insert(sampler_key(&a, &b));
        self.leases.insert(annotator.to_owned(), Lease { a: a.clone(), b: b.clone(), until: now + self.lease });
        Some((a, b))
    }

    /// Whether `annotator` holds the pair (a, b), in either order, now.
    pub fn holds(&mut self, annotator: &str, a: &str, b: &str, now: Instant) -> bool {
        self.expire(now);
        self.leases.get(annotator).is_some_and(|l| sampler_key(&l.a, &l.b) == sampler_key(a, b))
    }

    /// Whether `episode` is in a pair `annotator` was handed (open, labelled or lapsed): the
    /// episodes whose frames they may fetch.
    pub fn was_handed(&self, annotator: &str, episode: &str) -> bool {
        self.seen.get(annotator).is_some_and(|s| s.iter().any(|(a, b)| a == episode || b == episode))
    }

    /// Whether a label of `annotator` on (a, b) is taken now: their open pair, or a pair handed
    /// to them whose lease ran out while it still wants a label nobody else holds (a late answer
    /// is kept when it costs no one a pair); never a pair this server did not hand them (after a
    /// restart forgot the leases, a late answer is refused and the page asks for its next pair),
    /// and never a second label of theirs on one pair.
    pub fn may_submit(&mut self, annotator: &str, a: &str, b: &str, now: Instant) -> bool {
        if self.holds(annotator, a, b, now) {
            return true;
        }
        let key = sampler_key(a, b);
        // Only a pair handed to them: no one picks their own pairs past the assignment.
        let handed = self.seen.get(annotator).is_some_and(|s| s.contains(&key));
        let who = self.labelled.get(&key);
        let theirs = who.is_some_and(|w| w.iter().any(|x| x == annotator));
        handed && !theirs && who.map_or(0, Vec::len) + self.leased(&key) < self.overlap
    }

    /// A label of `annotator` on (a, b) was stored: the pair is theirs for good, their lease ends.
    pub fn stored(&mut self, annotator: &str, a: &str, b: &str) {
        let key = sampler_key(a, b);
        let who = self.labelled.entry(key.clone()).or_default();
        if !who.iter().any(|w| w == annotator) {
            who.push(annotator.to_owned());
        }
        self.seen.entry(annotator.to_owned()).or_default().insert(key.clone());
        if self.leases.get(annotator).is_some_and(|l| sampler_key(&l.a, &l.b) == key) {
            self.leases.remove(annotator);
        }
    }

    /// `annotator`'s label on (a, b) was retracted: the pair comes back to them, as their open one.
    pub fn retracted(&mut self, annotator: &str, a: &str, b: &str, now: Instant) {
        let key = sampler_key(a, b);
        if let Some(who) = self.labelled.get_mut(&key) {
            who.retain(|w| w != annotator);
            if who.is_empty() {
                self.labelled.remove(&key);
            }
        }
        self.leases.insert(annotator.to_owned(), Lease { a: a.to_owned(), b: b.to_owned(), until: now + self.lease });
    }

    fn expire(&mut self, now: Instant) {
        self.leases.retain(|_, l| l.until > now);
    }

    /// Leases open on `key`.
    fn leased(&self, key: &Key) -> usize {
        self.leases.values().filter(|l| sampler_key(&l.a, &l.b) == *key).count()
    }

    /// A labelled pair that still wants labels (overlap above 1) and `annotator` has not seen.
    fn second_opinion(&self, annotator: &str) -> Option<(String, String)> {
        if self.overlap < 2 {
            return None;
        }
        let seen = self.seen.get(annotator);
        self.labelled
            .iter()
            .filter(|(k, who)| who.len() + self.leased(k) < self.overlap && !seen.is_some_and(|s| s.contains(*k)))
            .map(|(k, _)| k.clone())
            .next()
    }

    /// A pair nobody has labelled or holds, and `annotator` has not seen.
    fn fresh(&mut self, annotator: &str) -> Option<(String, String)> {
        let mut exclude: HashSet<Key> = self.labelled.keys().cloned().collect();
        exclude.extend(self.leases.values().map(|l| sampler_key(&l.a, &l.b)));
        if let Some(s) = self.seen.get(annotator) {
            exclude.extend(s.iter().cloned());
        }
        match &self.scores {
            Some(scores) => {
                self.seed = self.seed.wrapping_add(1);
                UncertaintySampler::new(self.seed, 64, |a: &str, b: &str| uncertainty(scores, a, b))
                    .next_pair(&self.pool, &exclude)
            }
            None => self.uniform.next_pair(&self.pool, &exclude),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::{BTreeMap, HashSet};
    use std::time::{Duration, Instant};

    use fpl_core::oracle::sampler_key;

    use super::Assigner;

    fn pool(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("e{i}")).collect()
    }

    /// Two annotators with overlap 1: every pair goes to one of them only, and a pair asked for
    /// again before it is answered is the same pair.
    #[test]
    fn overlap_one_never_hands_a_pair_to_two_people() {
        let now = Instant::now();
        let mut s = Assigner::new(pool(6), &[], 1, Duration::from_mins(10), None, 3);
        let mut all = HashSet::new();
        for _ in 0..7 {
            for who in ["ann", "bob"] {
                let (a, b) = s.next(who, now).unwrap();
                assert_eq!(s.next(who, now), Some((a.clone(), b.clone())), "the open pair again");
                assert!(s.holds(who, &b, &a, now));
                assert!(all.insert(sampler_key(&a, &b)), "{a} {b} handed out twice");
                s.stored(who, &a, &b);
            }
        }
        // 15 pairs of 6 episodes; 14 handed out, one left, then none.
        assert!(s.next("ann", now).is_some());
        assert_eq!(s.next("bob", now), None);
    }

    /// Overlap 2: the second annotator gets the first one's labelled pairs, and nobody a third time.
    #[test]
    fn overlap_two_gives_each_pair_a_second_annotator() {
        let now = Instant::now();
        let mut s = Assigner::new(pool(8), &[], 2, Duration::from_mins(10), None, 1);
        let (a, b) = s.next("ann", now).unwrap();
        s.stored("ann", &a, &b);
        assert_eq!(s.next("bob", now).map(|(x, y)| sampler_key(&x, &y)), Some(sampler_key(&a, &b)));
        s.stored("bob", &a, &b);
        let (c, d) = s.next("cat", now).unwrap();
        assert_ne!(sampler_key(&c, &d), sampler_key(&a, &b), "a pair with two labels goes to no third person");
    }

    /// A lease that runs out puts its pair back: the next annotator gets it; the first no longer holds it.
    #[test]
    fn an_unanswered_pair_goes_back_after_its_lease() {
        let t0 = Instant::now();
        let mut s = Assigner::new(pool(2), &[], 1, Duration::from_secs(10), None, 1);
        let (a, b) = s.next("ann", t0).unwrap();
        assert_eq!(s.next("bob", t0 + Duration::from_secs(5)), None, "the only pair is leased");
        let later = t0 + Duration::from_secs(11);
        assert!(s.may_submit("ann", &a, &b, later), "a late answer nobody else took is kept");
        assert_eq!(s.next("bob", later).map(|(x, y)| sampler_key(&x, &y)), Some(sampler_key(&a, &b)));
        assert!(!s.holds("ann", &a, &b, later));
        assert!(!s.may_submit("ann", &a, &b, later), "once bob holds it, ann's late answer is refused");
        assert!(!s.may_submit("cat", &a, &b, later), "bob holds it");
        s.stored("bob", &a, &b);
        assert!(!s.may_submit("bob", &a, &b, later), "no second label of bob's");
    }

    /// The store's labels count at start, and a retraction hands the pair back to its annotator.
    #[test]
    fn stored_labels_count_and_undo_returns_the_pair() {
        let now = Instant::now();
        let rec = fpl_core::data::PairRecord {
            id: "p-000001".into(),
            annotator: "ann".into(),
            a: "e0".into(),
            b: "e1".into(),
            started_unix_ms: 0,
            ended_unix_ms: 0,
            labels: Vec::new(),
            submission: String::new(),
            content: Vec::new(),
        };
        let mut s = Assigner::new(pool(2), &[rec], 1, Duration::from_mins(1), None, 1);
        assert_eq!(s.next("bob", now), None, "e0-e1 is labelled already");
        s.retracted("ann", "e0", "e1", now);
        assert_eq!(s.next("ann", now), Some(("e0".into(), "e1".into())));
    }

    /// With scores, the most uncertain pair (equal scores) comes first.
    #[test]
    fn scores_put_the_uncertain_pair_first() {
        let now = Instant::now();
        let scores: BTreeMap<String, Vec<f32>> = [("e0", 0.0), ("e1", 5.0), ("e2", 0.01), ("e3", -5.0)]
            .iter()
            .map(|(k, v)| ((*k).into(), vec![*v]))
            .collect();
        let mut s = Assigner::new(pool(4), &[], 1, Duration::from_mins(1), Some(scores), 1);
        let (a, b) = s.next("ann", now).unwrap();
        assert_eq!(sampler_key(&a, &b), sampler_key("e0", "e2"));
    }
}
