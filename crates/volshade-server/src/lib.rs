//! `volshade serve`: the frame pipeline behind one browser page.
//!
//! An HTTP server (axum on tokio) serves the page, its assets embedded in
//! the binary (no CDN: it works offline), the volume's histogram for the
//! transfer-function editor, and a WebSocket per tab over which the page
//! sends its view as `render` flags ([`frames::PAGE_FLAGS`]) and receives
//! frames as PNG, rendered on the server by the library (the static mode
//! once a view rests). Only the newest request of a tab is rendered; while
//! the user drags the page asks for half-size frames, at rest for the full
//! frame, byte for byte what `volshade render` writes for the flags it
//! reports.
//!
//! **Safe by default**: it binds to 127.0.0.1 unless told otherwise; a
//! random token in the printed URL is required on every request and on the
//! WebSocket; only the named input is read (the page's flags name no
//! files); a message is at most [`MAX_MESSAGE_BYTES`] and a tab sends at
//! most [`MAX_MESSAGES_A_SECOND`]; a malformed message closes that tab's
//! connection with one logged line, and the other tabs go on.
//!
//! The seam for a cluster: [`Frames`] renders a request; a front for
//! `volshade-mpi` would put its ranks behind the same trait-free call.

pub mod frames;
mod session;

use anyhow::{bail, Context, Result};
use axum::extract::{Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
pub use frames::Frames;
use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// The page: HTML, CSS and JavaScript in one file.
const PAGE: &str = include_str!("../assets/index.html");

/// The largest WebSocket message a page may send.
pub const MAX_MESSAGE_BYTES: usize = 64 << 10;
/// The most messages a tab may send in one second.
pub const MAX_MESSAGES_A_SECOND: u32 = 250;
/// The most tabs connected at once.
pub const MAX_CONNECTIONS: usize = 32;

/// How `volshade serve` was asked to run.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// INPUT (a file or a generated volume; `None`: the default sphere).
    pub input: Option<String>,
    /// `render` flags every frame starts from.
    pub flags: Vec<String>,
    pub bind: IpAddr,
    /// 0: any free port.
    pub port: u16,
    pub threads: usize,
}

impl ServeOptions {
    /// From the words after `serve`: INPUT, `--port P`, `--bind ADDR`,
    /// `--threads N`, and render's flags.
    pub fn parse(words: &[String]) -> Result<ServeOptions> {
        let mut options = ServeOptions {
            input: None,
            flags: Vec::new(),
            bind: IpAddr::from([127, 0, 0, 1]),
            port: 8765,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        };
        let mut k = 0;
        while k < words.len() {
            let word = &words[k];
            let (name, inline) = match word.split_once('=') {
                Some((n, v)) if n.starts_with("--") => (n, Some(v.to_string())),
                _ => (word.as_str(), None),
            };
            let mut value = || -> Result<String> {
                if let Some(v) = &inline {
                    return Ok(v.clone());
                }
                k += 1;
                words
                    .get(k)
                    .cloned()
                    .with_context(|| format!("{name}: needs a value"))
            };
            match name {
                "--port" => {
                    let v = value()?;
                    options.port = v
                        .parse()
                        .ok()
                        .with_context(|| format!("--port: '{v}' is not a port; 0..=65535"))?;
                }
                "--bind" => {
                    let v = value()?;
                    options.bind = v.parse().ok().with_context(|| {
                        format!("--bind: '{v}' is not an IP address (e.g. 127.0.0.1 or 0.0.0.0)")
                    })?;
                }
                "--threads" => {
                    let v = value()?;
                    options.threads = v
                        .parse()
                        .ok()
                        .filter(|t| (1..=256).contains(t))
                        .with_context(|| format!("--threads: '{v}' is not in 1..=256"))?;
                }
                "-o" | "--output" | "--json" => {
                    bail!("{name}: serve writes no file; the page's screenshot button downloads the frame")
                }
                _ if options.input.is_none()
                    && options.flags.is_empty()
                    && !word.starts_with('-') =>
                {
                    options.input = Some(word.clone())
                }
                _ => options.flags.push(word.clone()),
            }
            k += 1;
        }
        Ok(options)
    }
}

/// A random token: 128 bits from the system's generator.
fn random_token() -> Result<String> {
    let mut bytes = [0u8; 16];
    use std::io::Read;
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("/dev/urandom: a token needs the system's random numbers")?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// The server's state, shared by every request.
pub(crate) struct Shared {
    pub frames: Frames,
    token: String,
    pub connections: AtomicUsize,
    pub next_connection: AtomicUsize,
}

impl Shared {
    /// Whether a request's query carries the token (compared in time
    /// independent of where they differ).
    fn authorised(&self, query: &HashMap<String, String>) -> bool {
        let Some(given) = query.get("token") else {
            return false;
        };
        let (a, b) = (given.as_bytes(), self.token.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
    }
}

fn refused() -> Response {
    (
        StatusCode::FORBIDDEN,
        "volshade serve: this address needs the token printed with the URL\n",
    )
        .into_response()
}

async fn page(
    State(shared): State<Arc<Shared>>,
    Query(q): Query<HashMap<String, String>>,
) -> Response {
    if !shared.authorised(&q) {
        return refused();
    }
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        PAGE,
    )
        .into_response()
}

async fn info(
    State(shared): State<Arc<Shared>>,
    Query(q): Query<HashMap<String, String>>,
) -> Response {
    if !shared.authorised(&q) {
        return refused();
    }
    let s = shared.clone();
    let result = tokio::task::spawn_blocking(move || -> Result<serde_json::Value> {
        let mut d = s.frames.describe()?;
        d["histogram"] = serde_json::json!(s.frames.histogram()?.to_vec());
        Ok(d)
    })
    .await;
    match result {
        Ok(Ok(v)) => ([(header::CONTENT_TYPE, "application/json")], v.to_string()).into_response(),
        Ok(Err(e)) => (StatusCode::INTERNAL_SERVER_ERROR, format!("{e:#}")).into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
    }
}

async fn socket(
    State(shared): State<Arc<Shared>>,
    Query(q): Query<HashMap<String, String>>,
    upgrade: Result<
        axum::extract::ws::WebSocketUpgrade,
        axum::extract::ws::rejection::WebSocketUpgradeRejection,
    >,
) -> Response {
    if !shared.authorised(&q) {
        return refused();
    }
    let upgrade = match upgrade {
        Ok(u) => u,
        Err(e) => return e.into_response(),
    };
    if shared.connections.load(Ordering::SeqCst) >= MAX_CONNECTIONS {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("volshade serve: {MAX_CONNECTIONS} tabs are connected already\n"),
        )
            .into_response();
    }
    upgrade
        .max_message_size(MAX_MESSAGE_BYTES)
        .max_frame_size(MAX_MESSAGE_BYTES)
        .on_upgrade(move |ws| session::run(shared, ws))
}

/// Read the input, bind, print the URL and serve until Ctrl-C.
pub fn serve(options: ServeOptions) -> Result<()> {
    let frames = Frames::new(
        options.input.clone(),
        options.flags.clone(),
        options.threads,
    )?;
    let token = random_token()?;
    let shared = Arc::new(Shared {
        frames,
        token: token.clone(),
        connections: AtomicUsize::new(0),
        next_connection: AtomicUsize::new(1),
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("serve: the async runtime")?;
    runtime.block_on(async move {
        let address = SocketAddr::new(options.bind, options.port);
        let listener = tokio::net::TcpListener::bind(address)
            .await
            .with_context(|| format!("--bind/--port: cannot listen on {address}"))?;
        let bound = listener.local_addr()?;
        let host = match bound.ip() {
            IpAddr::V4(v) if v.is_unspecified() => "127.0.0.1".to_string(),
            IpAddr::V6(v) => format!("[{v}]"),
            ip => ip.to_string(),
        };
        println!(
            "volshade serve: http://{host}:{}/?token={token}",
            bound.port()
        );
        use std::io::Write;
        let _ = std::io::stdout().flush();
        let app = Router::new()
            .route("/", get(page))
            .route("/info", get(info))
            .route("/ws", get(socket))
            .with_state(shared);
        axum::serve(listener, app)
            .with_graceful_shutdown(async {
                let _ = tokio::signal::ctrl_c().await;
                eprintln!("volshade serve: stopped");
            })
            .await
            .context("serve")?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn serves_options_are_split_from_renders_flags() {
        let o = ServeOptions::parse(&words(
            "ct.nhdr --preset ct-bone --port 0 --bind=0.0.0.0 --threads 2",
        ))
        .unwrap();
        assert_eq!(o.input.as_deref(), Some("ct.nhdr"));
        assert_eq!(o.flags, words("--preset ct-bone"));
        assert_eq!(
            (o.port, o.bind.to_string(), o.threads),
            (0, "0.0.0.0".into(), 2)
        );
        let o = ServeOptions::parse(&words("--zoom 2")).unwrap();
        assert_eq!((o.input, o.flags), (None, words("--zoom 2")));
        for bad in [
            "x --port 70000",
            "x --bind here",
            "x -o f.png",
            "x --threads 0",
            "x --port",
        ] {
            let e = ServeOptions::parse(&words(bad)).unwrap_err().to_string();
            assert!(!e.contains('\n') && e.starts_with('-'), "{bad}: {e}");
        }
    }

    #[test]
    fn a_token_is_128_random_bits_and_only_it_is_authorised() {
        let a = random_token().unwrap();
        assert_eq!(a.len(), 32);
        assert_ne!(a, random_token().unwrap());
        let shared = Shared {
            frames: Frames::new(Some("sphere:size=8".into()), Vec::new(), 1).unwrap(),
            token: a.clone(),
            connections: AtomicUsize::new(0),
            next_connection: AtomicUsize::new(1),
        };
        let q = |t: &str| HashMap::from([("token".to_string(), t.to_string())]);
        assert!(shared.authorised(&q(&a)));
        assert!(!shared.authorised(&q(&a[..31])));
        assert!(!shared.authorised(&q(&"0".repeat(32))));
        assert!(!shared.authorised(&HashMap::new()));
    }
}
