//! Sentence-encoder speed on the benchmark's 80 axis phrasings (`scripts/bench.sh`'s text-encoder
//! figure without the PyTorch side): embeddings/s in batches of 32 and one text's latency, median
//! of 5 repeats. Needs `scripts/setup.sh`'s MiniLM files:
//! `cargo run --release -p fpl-core --no-default-features --features encoder --example encoder_speed`.

fn main() -> fpl_core::Result<()> {
    let a = [
        "speed",
        "how fast it finishes",
        "placed it gently",
        "right peg",
        "left peg",
        "smoothness",
        "quickly",
        "careful release",
        "bread first",
        "can placed",
        "dropped from high",
        "how quickly it finishes",
        "precision",
        "efficiency",
        "safety",
        "did not knock anything over",
    ];
    let b = ["", " overall", " at the end", " during transport", " of the gripper"];
    let texts: Vec<String> = a.iter().flat_map(|x| b.iter().map(move |y| format!("{x}{y}"))).collect();
    let lines: Vec<&str> = texts.iter().map(String::as_str).collect();
    let enc = fpl_core::axes::TextEncoder::load_default()?;
    enc.embed(&lines[..32])?;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut rates = Vec::new();
    for _ in 0..5 {
        let t0 = std::time::Instant::now();
        for chunk in lines.chunks(32) {
            enc.embed(chunk)?;
        }
        rates.push(lines.len() as f64 / t0.elapsed().as_secs_f64());
    }
    let mut single = Vec::new();
    for l in &lines[..50] {
        let t0 = std::time::Instant::now();
        enc.embed_one(l)?;
        single.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    eprintln!("{:.1} embeddings/s in batches of 32; one text {:.2} ms", median(rates), median(single));
    Ok(())
}
