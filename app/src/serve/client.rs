//! A minimal blocking HTTP/1.1 client for `fpl serve`'s API (one request per connection), for
//! `fpl bench serve` and the tests: what a browser sends, without a browser.

use std::io::{Read as _, Write as _};
use std::net::TcpStream;

/// The port of an `fpl serve --bind 127.0.0.1:0` child (stdout piped), from its first line.
pub fn port_of(child: &mut std::process::Child) -> anyhow::Result<u16> {
    use std::io::BufRead as _;
    let out = child.stdout.take().ok_or_else(|| anyhow::anyhow!("fpl serve's output is not piped"))?;
    let mut line = String::new();
    std::io::BufReader::new(out).read_line(&mut line)?;
    line.strip_prefix("listening on http://127.0.0.1:")
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .ok_or_else(|| anyhow::anyhow!("fpl serve did not start: {line:?}"))
}

/// One request to 127.0.0.1:`port`; the status and the body. A failed connection or a cut
/// answer is an error.
pub fn request(
    port: u16,
    method: &str,
    path: &str,
    token: Option<&str>,
    body: &str,
) -> std::io::Result<(u16, Vec<u8>)> {
    let mut s = TcpStream::connect(("127.0.0.1", port))?;
    s.set_nodelay(true)?;
    let auth = token.map_or_else(String::new, |t| format!("Authorization: Bearer {t}\r\n"));
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n{auth}Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes())?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw)?;
    let cut = || std::io::Error::other(format!("{method} {path}: no complete answer"));
    let head_end = raw.windows(4).position(|w| w == b"\r\n\r\n").ok_or_else(cut)?;
    let head = String::from_utf8_lossy(&raw[..head_end]).to_ascii_lowercase();
    let status = head.split_whitespace().nth(1).and_then(|c| c.parse().ok()).ok_or_else(cut)?;
    if head.contains("transfer-encoding: chunked") {
        return Err(std::io::Error::other(format!(
            "{method} {path}: a chunked answer (this client reads whole bodies)"
        )));
    }
    Ok((status, raw[head_end + 4..].to_vec()))
}

/// [`request`] with a JSON answer.
pub fn json(
    port: u16,
    method: &str,
    path: &str,
    token: Option<&str>,
    body: &str,
) -> std::io::Result<(u16, serde_json::Value)> {
    let (status, bytes) = request(port, method, path, token, body)?;
    let v = serde_json::from_slice(&bytes).map_err(|e| std::io::Error::other(format!("{path}: not JSON ({e})")))?;
    Ok((status, v))
}

/// The body of a submission of one label.
pub fn submission(id: &str, a: &str, b: &str, axis: &str, verdict: &str) -> String {
    serde_json::json!({
        "submission": id, "a": a, "b": b,
        "labels": [{ "axis": axis, "verdict": verdict, "seconds": 1.5 }]
    })
    .to_string()
}

/// The pair of a `/api/next` answer.
pub fn pair_of(next: &serde_json::Value) -> Option<(String, String)> {
    let p = next["pair"].as_object()?;
    Some((p["a"].as_str()?.to_owned(), p["b"].as_str()?.to_owned()))
}
