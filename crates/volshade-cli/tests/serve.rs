//! `volshade serve` without a browser: the URL it prints, the token every
//! request needs, bad flags refused before it listens. (The page itself is
//! driven in Chromium by python/tests/test_browser.py.)

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};

struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start(args: &[&str]) -> (Server, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .arg("serve")
        .args(args)
        .args(["--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .trim()
        .strip_prefix("volshade serve: ")
        .unwrap_or_else(|| panic!("{line}"))
        .to_string();
    (Server(child), url)
}

/// GET a path of the server; the status code and the body.
fn get(url: &str, path: &str) -> (u16, String) {
    let host = url
        .strip_prefix("http://")
        .unwrap()
        .split('/')
        .next()
        .unwrap();
    let mut s = TcpStream::connect(host).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut response = String::new();
    s.read_to_string(&mut response).unwrap();
    let status = response.split_whitespace().nth(1).unwrap().parse().unwrap();
    (status, response)
}

#[test]
fn the_page_and_its_data_need_the_printed_token() {
    let (_server, url) = start(&["sphere:size=16", "--size", "64x64"]);
    assert!(url.starts_with("http://127.0.0.1:"), "{url}");
    let token = url.split("token=").nth(1).unwrap();
    assert_eq!(token.len(), 32);
    let (status, body) = get(&url, &format!("/?token={token}"));
    assert_eq!(status, 200);
    assert!(body.contains("<title>volshade</title>"));
    let (status, body) = get(&url, &format!("/info?token={token}"));
    assert_eq!(status, 200);
    assert!(
        body.contains("\"histogram\"") && body.contains("\"dims\":[16,16,16]"),
        "{body}"
    );
    let wrong = format!(
        "{}{}",
        &token[..31],
        if token.ends_with('0') { '1' } else { '0' }
    );
    for path in [
        "/".to_string(),
        format!("/?token={wrong}"),
        "/info".into(),
        format!("/info?token={wrong}"),
        "/ws".into(),
        format!("/ws?token={}", &token[..8]),
    ] {
        assert_eq!(get(&url, &path).0, 403, "{path}");
    }
}

#[test]
fn bad_flags_and_inputs_are_refused_in_one_line_before_it_listens() {
    for (args, words) in [
        (&["--port", "x"][..], "--port"),
        (&["--bind", "somewhere"][..], "--bind"),
        (&["--zoom", "0"][..], "--zoom"),
        (&["nothing.nii"][..], "nothing.nii"),
        (&["-o", "x.png"][..], "-o"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
            .arg("serve")
            .args(args)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(o.stdout.is_empty(), "{args:?}: it printed a URL");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
        assert!(
            e.contains(words) && !e.contains("error: error"),
            "{args:?}: {e}"
        );
    }
}
