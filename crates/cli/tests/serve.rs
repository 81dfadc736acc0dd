//! The workbench's API over loopback: every endpoint, and the security rules (names never
//! paths, upload limit, token, Host and origin checks), with two jobs at once and a cancel.

mod common;

use common::*;
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

/// A `serve` on a free loopback port in `dir`; killed when dropped.
struct Server {
    child: Child,
    port: u16,
}

impl Server {
    fn start(dir: &Path, extra: &[&str]) -> Server {
        let mut args = vec!["serve", "--listen", "127.0.0.1:0", "--workspace", "ws"];
        args.extend_from_slice(extra);
        let (child, port) = spawn_listening(dir, &args);
        Server { child, port }
    }

    /// One request; the status and the body. `headers` go after Host.
    fn raw(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: &[u8],
    ) -> (u16, String) {
        let mut s = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
        let mut head = format!(
            "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\nContent-Length: {}\r\n",
            self.port,
            body.len()
        );
        for (k, v) in headers {
            head.push_str(&format!("{k}: {v}\r\n"));
        }
        head.push_str("\r\n");
        s.write_all(head.as_bytes()).unwrap();
        // A server that refuses a body early may close before it is all sent.
        let _ = s.write_all(body);
        let mut text = Vec::new();
        let _ = s.read_to_end(&mut text);
        let text = String::from_utf8_lossy(&text).into_owned();
        let status = text
            .split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .unwrap_or(0);
        let body = text.split_once("\r\n\r\n").map(|(_, b)| b).unwrap_or("");
        (status, dechunk(body))
    }

    fn get(&self, path: &str) -> (u16, String) {
        self.raw("GET", path, &[], b"")
    }

    fn json(&self, method: &str, path: &str, body: &Value) -> (u16, Value) {
        let (status, text) = self.raw(
            method,
            path,
            &[("Content-Type", "application/json")],
            body.to_string().as_bytes(),
        );
        (
            status,
            serde_json::from_str(&text).unwrap_or(Value::String(text)),
        )
    }

    fn get_json(&self, path: &str) -> Value {
        let (status, text) = self.get(path);
        assert_eq!(status, 200, "{path}: {text}");
        serde_json::from_str(&text).unwrap()
    }

    /// Waits for job `id` to finish; its summary.
    fn finished(&self, id: u64) -> Value {
        let started = Instant::now();
        loop {
            let job = self.get_json(&format!("/api/jobs/{id}"));
            let state = job["status"]["state"].as_str().unwrap().to_string();
            if state == "done" || state == "failed" {
                return job;
            }
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "job {id} did not end"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The body of a chunked response, joined; any other body as it is.
fn dechunk(body: &str) -> String {
    let mut out = String::new();
    let mut rest = body;
    loop {
        let Some((size, after)) = rest.split_once("\r\n") else {
            return body.to_string();
        };
        let Ok(n) = usize::from_str_radix(size.trim(), 16) else {
            return body.to_string();
        };
        if n == 0 || after.len() < n {
            return if n == 0 { out } else { body.to_string() };
        }
        out.push_str(&after[..n]);
        rest = after[n..].trim_start_matches("\r\n");
    }
}

fn with_sets(dir: &Path) {
    ok(dir, &["datasets", "--out", "ws/data"]);
}

#[test]
fn the_page_its_assets_and_the_signals_api() {
    let d = tempfile::tempdir().unwrap();
    let s = Server::start(d.path(), &[]);
    assert_eq!(s.get_json("/api/health"), json!({ "status": "ok" }));
    let (status, page) = s.get("/");
    assert!(
        status == 200 && page.contains("gimbal-sysid workbench"),
        "{page}"
    );
    for asset in [
        "app.js",
        "plot.js",
        "style.css",
        "vendor/uplot/uPlot.esm.js",
        "vendor/uplot/LICENSE",
    ] {
        assert_eq!(s.get(&format!("/assets/{asset}")).0, 200, "{asset}");
    }
    assert_eq!(s.get("/assets/../Cargo.toml").0, 404);
    let kinds = s.get_json("/api/signals");
    assert_eq!(kinds["kinds"].as_array().unwrap().len(), 9);
    let (status, preview) = s.json(
        "POST",
        "/api/signals/preview",
        &json!({ "kind": "chirp", "params": { "duration": "0.4", "amplitude": 0.2 } }),
    );
    assert_eq!(status, 200, "{preview}");
    assert_eq!(preview["samples"], 1000);
    assert_eq!(preview["u"].as_array().unwrap().len(), 1000);
    // The same messages as the command line, naming the flag.
    let (status, e) = s.json(
        "POST",
        "/api/signals/preview",
        &json!({ "kind": "chirp", "params": { "duration": "-1" } }),
    );
    assert_eq!(status, 400);
    assert!(e["error"].as_str().unwrap().contains("duration"), "{e}");
    let (status, e) = s.json(
        "POST",
        "/api/signals/preview",
        &json!({ "kind": "step", "params": { "order": 5 } }),
    );
    assert!(
        status == 400 && e["error"].as_str().unwrap().contains("order"),
        "{e}"
    );
    let (status, saved) = s.json(
        "POST",
        "/api/signals/save",
        &json!({ "kind": "random-steps", "params": { "duration": 2 }, "name": "u.csv" }),
    );
    assert_eq!(status, 200, "{saved}");
    let files = s.get_json("/api/files");
    assert_eq!(files[0]["name"], "u.csv");
    let data = s.get_json("/api/files/u.csv/data?outputs=1");
    assert_eq!(data["samples"], 5000);
}

#[test]
fn uploads_are_read_before_they_land_and_names_never_reach_the_file_system() {
    let d = tempfile::tempdir().unwrap();
    let s = Server::start(d.path(), &["--max-upload-mb", "1"]);
    let good = "t,u,y\n0,0,0\n0.0004,1,0.5\n0.0008,0,0.25\n";
    let (status, up) = s.raw("PUT", "/api/files/run.csv", &[], good.as_bytes());
    assert_eq!(status, 200, "{up}");
    let up: Value = serde_json::from_str(&up).unwrap();
    assert_eq!(
        (up["samples"].as_u64(), up["fs"].as_f64()),
        (Some(3), Some(2500.0))
    );
    // Excel and MATLAB files are read by their format.
    ok(
        d.path(),
        &["signal", "chirp", "--duration", "0.2", "-o", "chirp.xlsx"],
    );
    let xlsx = std::fs::read(d.path().join("chirp.xlsx")).unwrap();
    let (status, up) = s.raw("PUT", "/api/files/chirp.xlsx", &[], &xlsx);
    assert_eq!(status, 200, "{up}");
    assert!(up.contains("\"samples\":500"), "{up}");
    let (status, e) = s.raw("PUT", "/api/files/fake.xlsx", &[], good.as_bytes());
    assert!(status == 400 && e.contains("fake.xlsx"), "{e}");
    // Malformed: the reader's message with the line, and nothing stored.
    let (status, e) = s.raw(
        "PUT",
        "/api/files/bad.csv",
        &[],
        b"t,u,y\n0,0,0\n0.0004,x,1\n",
    );
    assert_eq!(status, 400);
    assert!(e.contains("bad.csv") && e.contains("line 3"), "{e}");
    assert_eq!(s.get("/api/files/bad.csv").0, 404);
    // Over the limit: refused by size, nothing stored.
    let big = vec![b'1'; 1_500_000];
    let (status, e) = s.raw("PUT", "/api/files/big.csv", &[], &big);
    assert_eq!(status, 413, "{e}");
    assert!(e.contains("upload limit"), "{e}");
    // Names, never paths.
    for name in [
        "..%2F..%2Fescape.csv",
        "%2Fetc%2Fpasswd",
        ".hidden.csv",
        "a%5Cb.csv",
        "run.exe",
    ] {
        let (status, e) = s.raw("PUT", &format!("/api/files/{name}"), &[], good.as_bytes());
        assert_eq!(status, 400, "{name}: {e}");
    }
    assert_eq!(s.get("/api/files/..%2F..%2Fport.txt").0, 400);
    assert!(!d.path().join("escape.csv").exists());
    let listed: Vec<String> = s
        .get_json("/api/files")
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(listed, ["chirp.xlsx", "run.csv"]);
    let (status, body) = s.get("/api/files/run.csv");
    assert_eq!((status, body.as_str()), (200, good));
    assert_eq!(s.raw("DELETE", "/api/files/run.csv", &[], b"").0, 200);
    assert_eq!(s.get("/api/files/run.csv").0, 404);
}

#[test]
fn the_token_the_host_and_the_origin_are_checked() {
    let d = tempfile::tempdir().unwrap();
    let token = "0123456789abcdef0123";
    let s = Server::start(d.path(), &["--token", token]);
    assert_eq!(s.get("/api/health").0, 401);
    let bearer = format!("Bearer {token}");
    assert_eq!(
        s.raw("GET", "/api/health", &[("Authorization", &bearer)], b"")
            .0,
        200
    );
    assert_eq!(s.get(&format!("/api/health?token={token}")).0, 200);
    assert_eq!(
        s.raw(
            "GET",
            "/api/health",
            &[("Authorization", "Bearer wrong")],
            b""
        )
        .0,
        401
    );
    // The page itself loads without it (it holds no data); its API calls carry it.
    assert_eq!(s.get("/").0, 200);
    // Another Host (DNS rebinding) is refused, token or not.
    let mut stream = TcpStream::connect(("127.0.0.1", s.port)).unwrap();
    write!(stream, "GET /api/health?token={token} HTTP/1.1\r\nHost: evil.example:80\r\nConnection: close\r\n\r\n").unwrap();
    let mut text = String::new();
    stream.read_to_string(&mut text).unwrap();
    assert!(text.starts_with("HTTP/1.1 421"), "{text}");
    // A state-changing request from another origin is refused.
    let (status, e) = s.raw(
        "POST",
        &format!("/api/signals/save?token={token}"),
        &[
            ("Origin", "http://evil.example"),
            ("Content-Type", "application/json"),
        ],
        json!({ "kind": "step", "name": "x.csv" })
            .to_string()
            .as_bytes(),
    );
    assert_eq!(status, 403, "{e}");
    let origin = format!("http://127.0.0.1:{}", s.port);
    let (status, e) = s.raw(
        "POST",
        &format!("/api/signals/save?token={token}"),
        &[("Origin", &origin), ("Content-Type", "application/json")],
        json!({ "kind": "step", "name": "x.csv" })
            .to_string()
            .as_bytes(),
    );
    assert_eq!(status, 200, "{e}");
    // A short token is refused at the start.
    fails(
        d.path(),
        &[
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--token",
            "short",
            "--workspace",
            "ws2",
        ],
        &["--token", "16"],
    );
}

#[test]
fn two_training_jobs_finish_one_is_cancelled_and_the_model_loads_in_the_cli() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    with_sets(dir);
    let s = Server::start(dir, &["--workers", "2"]);
    let train = |model: &str, args: &[&str]| {
        let (status, r) = s.json(
            "POST",
            "/api/train",
            &json!({ "data": ["random.csv"], "model": model, "args": args }),
        );
        assert_eq!(status, 200, "{r}");
        r["job"].as_u64().unwrap()
    };
    let sp = train(
        "sp.json",
        &["--hidden", "2", "--epochs", "20", "--trials", "2"],
    );
    let hybrid = train(
        "hybrid.json",
        &["--structure", "hybrid", "--hidden", "4", "--epochs", "5"],
    );
    // Long enough to be cancelled while it runs.
    let long = train(
        "long.json",
        &["--hidden", "5", "--epochs", "100000", "--trials", "1"],
    );
    // The stream of the first: epoch batches, then its end.
    let (status, stream) = s.get(&format!("/api/jobs/{sp}/events"));
    assert_eq!(status, 200);
    assert!(
        stream.contains("event: epochs") && stream.contains("event: end"),
        "{stream}"
    );
    for id in [sp, hybrid] {
        let job = s.finished(id);
        assert_eq!(job["status"]["state"], "done", "{job}");
        assert!(
            job["report"].as_str().unwrap().contains("model written"),
            "{job}"
        );
        assert!(job["events"].as_u64().unwrap() > 5, "{job}");
    }
    let started = Instant::now();
    while s.get_json(&format!("/api/jobs/{long}"))["events"].as_u64() < Some(3) {
        assert!(started.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        s.raw("POST", &format!("/api/jobs/{long}/cancel"), &[], b"")
            .0,
        200
    );
    let job = s.finished(long);
    assert!(
        job["report"].as_str().unwrap().contains("cancelled"),
        "{job}"
    );
    // Models: listed, renamed, evaluated, downloaded and loaded by the command line.
    let models = s.get_json("/api/models");
    let names: Vec<&str> = models
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["hybrid.json", "long.json", "sp.json"]);
    let (status, r) = s.json(
        "POST",
        "/api/models/sp.json/rename",
        &json!({ "to": "thesis.json" }),
    );
    assert_eq!(status, 200, "{r}");
    let (status, r) = s.json(
        "POST",
        "/api/models/hybrid.json/rename",
        &json!({ "to": "../x.json" }),
    );
    assert_eq!(status, 400, "{r}");
    let (status, r) = s.json(
        "POST",
        "/api/eval",
        &json!({ "model": "hybrid.json", "data": "sine5.csv", "mode": "free-run", "rest_start": true }),
    );
    assert_eq!(status, 200, "{r}");
    // The figures `eval` gives in the terminal.
    let cli: Value = serde_json::from_str(&ok(
        dir,
        &[
            "eval",
            "--model",
            "ws/models/hybrid.json",
            "--data",
            "ws/data/sine5.csv",
            "--mode",
            "free-run",
            "--rest-start",
            "--json",
        ],
    ))
    .unwrap();
    assert_eq!(r["metrics"][0]["fit_pct"], cli["fit_pct"], "{r} {cli}");
    assert_eq!(r["predicted"][0].as_array().unwrap().len(), 3500);
    let (status, body) = s.get("/api/models/thesis.json");
    assert_eq!(status, 200);
    std::fs::write(dir.join("downloaded.json"), body).unwrap();
    // Its C export, as `export --lang c` writes it.
    let (status, h) = s.get("/api/models/thesis.json/c/h");
    assert!(status == 200 && h.contains("thesis_step"), "{h}");
    assert_eq!(s.get("/api/models/thesis.json/c/x").0, 404);
    let (status, c) = s.get("/api/models/hybrid.json/c/c");
    assert!(status == 200 && c.contains("hybrid_step"), "{c}");
    let said = ok(
        dir,
        &[
            "eval",
            "--model",
            "downloaded.json",
            "--data",
            "ws/data/sine5.csv",
        ],
    );
    assert!(said.contains("scored samples"), "{said}");
    // Bad requests: a path flag, a file not in the workspace, an unknown job.
    let (status, r) = s.json(
        "POST",
        "/api/train",
        &json!({ "data": ["random.csv"], "model": "m.json", "args": ["--data", "/etc/passwd"] }),
    );
    assert!(
        status == 400 && r["error"].as_str().unwrap().contains("--data"),
        "{r}"
    );
    let (status, _) = s.json(
        "POST",
        "/api/train",
        &json!({ "data": ["none.csv"], "model": "m.json" }),
    );
    assert_eq!(status, 404);
    let (status, r) = s.json(
        "POST",
        "/api/train",
        &json!({ "data": ["random.csv"], "model": "m.json", "args": ["--hidden", "0"] }),
    );
    assert_eq!(status, 200, "settings are checked in the job: {r}");
    let failed = s.finished(r["job"].as_u64().unwrap());
    assert_eq!(failed["status"]["state"], "failed", "{failed}");
    assert!(
        failed["status"]["message"]
            .as_str()
            .unwrap()
            .contains("hidden"),
        "{failed}"
    );
    assert_eq!(s.get("/api/jobs/999").0, 404);
    // The server is still up, and says how much memory it holds with its finished jobs.
    let memory = s.get_json("/api/memory");
    assert_eq!(memory["jobs"], 4);
    assert!(memory["rss_kb"].as_u64().unwrap() > 0, "{memory}");
}

#[test]
fn designs_experiments_analyses_and_the_study_through_the_api() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    with_sets(dir);
    let s = Server::start(dir, &[]);
    // signal design, its form from the command's flags.
    let form = s.get_json("/api/signals/design/form");
    let flags: Vec<&str> = form["flags"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["flag"].as_str().unwrap())
        .collect();
    assert!(
        flags.contains(&"--max-angle") && !flags.contains(&"--output"),
        "{flags:?}"
    );
    let design_args = json!([
        "--max-angle",
        "50%",
        "--band",
        "0.5:50",
        "--duration",
        "2",
        "--u-max",
        "10"
    ]);
    let (status, r) = s.json(
        "POST",
        "/api/signals/design",
        &json!({ "args": design_args, "name": "d.csv" }),
    );
    assert_eq!(status, 200, "{r}");
    let peak = r["design"]["peak_angle"].as_f64().unwrap();
    assert!(peak <= 0.05 && peak > 0.049, "{r}");
    for (args, name, words) in [
        (json!(["-o", "/tmp/x.csv"]), "x.csv", "-o"),
        (json!(["--model", "/etc/passwd"]), "x.csv", "--model"),
        (design_args.clone(), "../x.csv", "not a file name"),
        (
            json!(["--band", "5:1", "--max-angle", "0.01", "--duration", "2"]),
            "x.csv",
            "--band",
        ),
    ] {
        let (status, r) = s.json(
            "POST",
            "/api/signals/design",
            &json!({ "args": args, "name": name }),
        );
        assert!(
            status == 400 && r["error"].as_str().unwrap().contains(words),
            "{words}: {r}"
        );
    }
    // The safety check, then the experiment on the virtual gimbal: the record is the
    // simulation, bit for bit.
    let request = json!({ "input": "d.csv", "device": "virtual", "pace": "fast", "guard_plant": "twin", "output": "run.csv" });
    let (status, check) = s.json("POST", "/api/experiment/check", &request);
    assert_eq!(status, 200, "{check}");
    assert_eq!(check["guard"]["peak_angle"].as_f64(), Some(peak));
    let (status, r) = s.json("POST", "/api/experiment", &request);
    assert_eq!(status, 200, "{r}");
    let job = s.finished(r["job"].as_u64().unwrap());
    assert_eq!(job["status"]["state"], "done", "{job}");
    assert!(job["events"].as_u64().unwrap() > 0);
    ok(
        dir,
        &[
            "plant",
            "simulate",
            "--input",
            "ws/data/d.csv",
            "--seed",
            "1",
            "-o",
            "sim.csv",
        ],
    );
    assert_eq!(
        csv_column(&dir.join("ws/data/run.csv"), "y"),
        csv_column(&dir.join("sim.csv"), "y")
    );
    // In real time, aborted: the device ramps down, only a partial record is left.
    let (status, r) = s.json(
        "POST",
        "/api/experiment",
        &json!({ "input": "sine35.csv", "device": "virtual", "pace": "realtime", "output": "stopped.csv" }),
    );
    assert_eq!(status, 200, "{r}");
    let id = r["job"].as_u64().unwrap();
    let started = Instant::now();
    while s.get_json(&format!("/api/jobs/{id}"))["events"].as_u64() < Some(2) {
        assert!(started.elapsed() < Duration::from_secs(30));
        std::thread::sleep(Duration::from_millis(20));
    }
    s.raw("POST", &format!("/api/jobs/{id}/cancel"), &[], b"");
    let job = s.finished(id);
    let message = job["status"]["message"].as_str().unwrap_or_default();
    assert!(
        message.contains("HOST_ABORT") && message.contains("stopped.partial.run1.csv"),
        "{job}"
    );
    assert!(!dir.join("ws/data/stopped.csv").exists());
    assert!(dir.join("ws/data/stopped.partial.run1.csv").exists());
    // A record in part, with the command line's data checks.
    let part = s.get_json("/api/files/sine5.csv/data?range=100:600&outputs=y_true");
    assert_eq!(
        (
            part["samples"].as_u64(),
            part["outputs"][0]["name"].as_str()
        ),
        (Some(500), Some("y_true"))
    );
    let (status, e) = s.get("/api/files/sine5.csv/data?outputs=nope");
    assert!(status == 400 && e.contains("no column named `nope`"), "{e}");
    // Bode, residual tests and stability of a model trained here.
    let (_, r) = s.json(
        "POST",
        "/api/train",
        &json!({ "data": ["random.csv"], "model": "m.json", "args": ["--epochs", "10"] }),
    );
    assert_eq!(
        s.finished(r["job"].as_u64().unwrap())["status"]["state"],
        "done"
    );
    let (status, a) = s.json(
        "POST",
        "/api/analysis",
        &json!({ "models": ["m.json"], "data": "chirp.csv", "rest_start": true }),
    );
    assert_eq!(status, 200, "{a}");
    assert!(
        ["stable", "marginal", "unstable"]
            .contains(&a["validate"][0]["stability"].as_str().unwrap()),
        "{a}"
    );
    assert!(a["validate"][0]["whiteness_pass"].is_boolean(), "{a}");
    assert!(a["bode_svg"].as_str().unwrap().contains("<svg"), "{a}");
    // The quick study, its progress and its report.
    let (status, r) = s.json(
        "POST",
        "/api/study",
        &json!({ "name": "quick", "quick": true }),
    );
    assert_eq!(status, 200, "{r}");
    let job = s.finished(r["job"].as_u64().unwrap());
    assert_eq!(job["status"]["state"], "done", "{job}");
    let events = s.get_json(&format!("/api/jobs/{}", job["id"]))["event_list"].clone();
    assert!(
        events.as_array().unwrap().iter().any(|e| e["stage"] == 4),
        "{events}"
    );
    assert_eq!(s.get_json("/api/reports")[0]["name"], "quick");
    let (status, html) = s.get("/api/reports/quick");
    assert!(status == 200 && html.contains("Recommendation"));
    assert_eq!(s.get("/api/reports/..%2F..").0, 400);
    assert_eq!(s.get("/api/reports/none").0, 404);
}
