//! Test support, not API: a minimal blocking HTTP/1.1 client for `mmgrasp serve` on loopback, for
//! the tests and the load benchmark (each includes this file as a module). Written by hand (a dozen lines over `TcpStream`) so that it can also send
//! what client libraries refuse to: lying lengths, cut bodies.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

/// The multipart boundary [`multipart`] uses.
pub const BOUNDARY: &str = "mmgraspLoopbackBoundary7d1c";

/// One exchange: writes `head` and `body`, reads the response to its end (`Connection: close`);
/// returns the status and the body.
pub fn exchange(addr: SocketAddr, head: &str, body: &[u8]) -> std::io::Result<(u16, Vec<u8>)> {
    let mut s = TcpStream::connect(addr)?;
    s.set_read_timeout(Some(Duration::from_secs(300)))?;
    s.write_all(head.as_bytes())?;
    // The server may answer (413) and close before the whole body is written.
    let _ = s.write_all(body);
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let split = out
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("no response head"))?;
    let head = String::from_utf8_lossy(&out[..split]).to_string();
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| std::io::Error::other(format!("bad status line {head:?}")))?;
    Ok((status, out[split + 4..].to_vec()))
}

/// A request with a body of `content_type`; the answer as JSON (a string when it is not JSON).
pub fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    content_type: &str,
    body: &[u8],
) -> std::io::Result<(u16, serde_json::Value)> {
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: localhost\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let (status, body) = exchange(addr, &head, body)?;
    let json = serde_json::from_slice(&body)
        .unwrap_or_else(|_| serde_json::Value::String(String::from_utf8_lossy(&body).into()));
    Ok((status, json))
}

/// A `multipart/form-data` body of named parts, with [`BOUNDARY`].
pub fn multipart(parts: &[(&str, &[u8])]) -> Vec<u8> {
    let mut b = Vec::new();
    for (name, bytes) in parts {
        b.extend(
            format!("--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{name}\"\r\nContent-Type: application/octet-stream\r\n\r\n")
                .as_bytes(),
        );
        b.extend_from_slice(bytes);
        b.extend(b"\r\n");
    }
    b.extend(format!("--{BOUNDARY}--\r\n").as_bytes());
    b
}

/// `POST /v1/grasps` with multipart `parts`.
pub fn post_grasps(
    addr: SocketAddr,
    parts: &[(&str, &[u8])],
) -> std::io::Result<(u16, serde_json::Value)> {
    request(
        addr,
        "POST",
        "/v1/grasps",
        &format!("multipart/form-data; boundary={BOUNDARY}"),
        &multipart(parts),
    )
}
