//! One tab's WebSocket: requests in, frames out, the newest request only.
//!
//! A request is a text message `{"id": N, "flags": [[NAME, VALUE], ...],
//! "rest": BOOL}` (names from [`crate::frames::PAGE_FLAGS`]). Each answer
//! is a text message `{"id", "ms", "width", "height", "prepared",
//! "command"}` followed by the frame as a binary PNG message, or `{"id",
//! "error"}` for flags render would refuse. While a frame renders, newer
//! requests replace the one waiting. Anything else (not JSON, another
//! shape, unknown flags, a binary message, too large, too many a second)
//! closes the connection with one logged line.

use crate::frames::request_flags;
use crate::{Shared, MAX_MESSAGES_A_SECOND};
use axum::extract::ws::{Message, WebSocket};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

struct Request {
    id: u64,
    flags: Vec<String>,
    rest: bool,
}

fn parse(text: &str) -> Result<Request, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let object = v.as_object().ok_or("not a JSON object")?;
    if let Some(k) = object
        .keys()
        .find(|k| !["id", "flags", "rest"].contains(&k.as_str()))
    {
        return Err(format!(
            "unknown field '{}'",
            k.chars().take(40).collect::<String>()
        ));
    }
    let id = object
        .get("id")
        .and_then(|v| v.as_u64())
        .ok_or("'id' is not a whole number")?;
    let rest = object
        .get("rest")
        .is_some_and(|v| v.as_bool() == Some(true));
    let mut pairs = Vec::new();
    for pair in object
        .get("flags")
        .and_then(|v| v.as_array())
        .ok_or("'flags' is not a list")?
    {
        match pair.as_array().map(|p| p.as_slice()) {
            Some([serde_json::Value::String(n), serde_json::Value::String(v)]) => {
                pairs.push((n.clone(), v.clone()))
            }
            _ => return Err("a flag is not a [name, value] pair of strings".into()),
        }
    }
    Ok(Request {
        id,
        flags: request_flags(&pairs)?,
        rest,
    })
}

/// Counts a tab's connection while it lasts.
struct Connected(Arc<Shared>);

impl Drop for Connected {
    fn drop(&mut self) {
        self.0.connections.fetch_sub(1, Ordering::SeqCst);
    }
}

type Done = (Request, anyhow::Result<crate::frames::Rendered>, String);

pub(crate) async fn run(shared: Arc<Shared>, mut ws: WebSocket) {
    let n = shared.next_connection.fetch_add(1, Ordering::SeqCst);
    shared.connections.fetch_add(1, Ordering::SeqCst);
    let _connected = Connected(shared.clone());
    let log = |why: &str| eprintln!("volshade serve: tab {n}: {why}; connection closed");
    let mut pending: Option<Request> = None;
    let mut running: Option<tokio::task::JoinHandle<Done>> = None;
    let (mut second, mut count) = (Instant::now(), 0u32);
    loop {
        if running.is_none() {
            if let Some(r) = pending.take() {
                let s = shared.clone();
                running = Some(tokio::task::spawn_blocking(move || {
                    let frame = s.frames.render(&r.flags, r.rest);
                    let command = s.frames.command(&r.flags);
                    (r, frame, command)
                }));
            }
        }
        tokio::select! {
            message = ws.recv() => match message {
                None | Some(Ok(Message::Close(_))) => break,
                Some(Err(e)) => {
                    log(&format!("{e}"));
                    break;
                }
                Some(Ok(Message::Text(text))) => {
                    if second.elapsed().as_secs_f64() >= 1.0 {
                        (second, count) = (Instant::now(), 0);
                    }
                    count += 1;
                    if count > MAX_MESSAGES_A_SECOND {
                        log(&format!("more than {MAX_MESSAGES_A_SECOND} messages in a second"));
                        break;
                    }
                    match parse(text.as_str()) {
                        Ok(r) => pending = Some(r),
                        Err(why) => {
                            log(&format!("malformed message: {why}"));
                            break;
                        }
                    }
                }
                Some(Ok(Message::Binary(_))) => {
                    log("malformed message: a binary message (requests are text)");
                    break;
                }
                Some(Ok(_)) => {}
            },
            done = async { running.as_mut().expect("a frame renders").await }, if running.is_some() => {
                running = None;
                let sent = match done {
                    Ok((r, Ok(frame), command)) => {
                        let meta = serde_json::json!({
                            "id": r.id,
                            "ms": frame.ms,
                            "width": frame.width,
                            "height": frame.height,
                            "prepared": frame.prepared,
                            "zoom": frame.zoom,
                            "rest": r.rest,
                            "command": command,
                        });
                        match ws.send(Message::Text(meta.to_string().into())).await {
                            Ok(()) => ws.send(Message::Binary(frame.png.into())).await,
                            Err(e) => Err(e),
                        }
                    }
                    Ok((r, Err(e), _)) => {
                        let answer = serde_json::json!({"id": r.id, "error": format!("{e:#}")});
                        ws.send(Message::Text(answer.to_string().into())).await
                    }
                    Err(e) => {
                        log(&format!("the frame's task failed: {e}"));
                        break;
                    }
                };
                if sent.is_err() {
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_well_formed_requests_parse() {
        let r = parse(r#"{"id": 3, "flags": [["zoom", "2"]], "rest": true}"#).unwrap();
        assert_eq!(
            (r.id, r.rest, r.flags),
            (3, true, vec!["--zoom=2".to_string()])
        );
        for bad in [
            "zoom 2",
            "[1]",
            r#"{"id": -1, "flags": []}"#,
            r#"{"id": 1, "flags": [["zoom"]]}"#,
            r#"{"id": 1, "flags": [["zoom", 2]]}"#,
            r#"{"id": 1, "flags": [], "path": "/etc"}"#,
            r#"{"id": 1, "flags": [["raw-dims", "1,1,1"]]}"#,
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }
}
