//! The web app in a real browser: headless Chromium (Debian's `chromium` and `chromium-driver`)
//! driven over the WebDriver protocol, spoken here as plain HTTP with JSON. The page loads and
//! draws the cart, a push key changes the episode against the same seed without it, and a run
//! trained from the page ends solved and its model then plays.
//!
//! Needs chromium and chromedriver on the PATH, so it is ignored by default; `.ci/run` installs
//! them and runs it: `cargo test --release --test browser -- --ignored`.

use std::net::{SocketAddr, TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use serde_json::{Value, json};

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn http(addr: SocketAddr, method: &str, path: &str, body: &Value) -> Value {
    let (_, body) = common::http(addr, method, path, body);
    serde_json::from_str(&body).unwrap_or_else(|e| panic!("{e}: {body}"))
}

/// A WebDriver client of one browser.
struct Browser {
    driver: SocketAddr,
    id: String,
    _chromedriver: Killed,
}

impl Browser {
    fn start() -> Browser {
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let child = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver on the PATH (Debian's chromium-driver)");
        let driver: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        let deadline = Instant::now() + Duration::from_secs(30);
        while TcpStream::connect(driver).is_err() {
            assert!(Instant::now() < deadline, "chromedriver did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        let args = [
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--window-size=1300,1150",
        ];
        let created = http(
            driver,
            "POST",
            "/session",
            &json!({"capabilities": {"alwaysMatch": {"goog:chromeOptions": {"args": args}}}}),
        );
        let id = created["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("{created}"))
            .to_string();
        Browser {
            driver,
            id,
            _chromedriver: Killed(child),
        }
    }

    fn call(&self, method: &str, what: &str, body: Value) -> Value {
        let answer = http(
            self.driver,
            method,
            &format!("/session/{}/{what}", self.id),
            &body,
        );
        assert!(answer["value"].get("error").is_none(), "{what}: {answer}");
        answer["value"].clone()
    }

    fn open(&self, url: &str) {
        self.call("POST", "url", json!({ "url": url }));
    }

    /// Runs `script` (a function body) in the page and returns what it returns.
    fn run(&self, script: &str) -> Value {
        self.call(
            "POST",
            "execute/sync",
            json!({ "script": script, "args": [] }),
        )
    }

    /// Waits until `script` returns something truthy, and returns it.
    fn until(&self, script: &str, what: &str) -> Value {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let v = self.run(script);
            if !(v.is_null() || v == false || v == 0) {
                return v;
            }
            assert!(Instant::now() < deadline, "waited a minute for {what}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn click(&self, css: &str) {
        let found = self.call(
            "POST",
            "element",
            json!({"using": "css selector", "value": css}),
        );
        let element = found
            .as_object()
            .unwrap()
            .values()
            .next()
            .unwrap()
            .as_str()
            .unwrap()
            .to_string();
        self.call("POST", &format!("element/{element}/click"), json!({}));
    }

    /// Presses and releases a key, as a person at the keyboard would.
    fn key(&self, key: &str) {
        self.call(
            "POST",
            "actions",
            json!({"actions": [{"type": "key", "id": "keyboard", "actions": [
                {"type": "keyDown", "value": key}, {"type": "keyUp", "value": key}]}]}),
        );
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = http(
            self.driver,
            "DELETE",
            &format!("/session/{}", self.id),
            &Value::Null,
        );
    }
}

/// Records the states of the frames of the next episode the page starts into `window.states`,
/// to its end (`window.ended`).
const RECORD: &str = "window.states = null; window.ended = false; \
    window.shown = window.shown || ws.onmessage; \
    ws.onmessage = (m) => { window.shown(m); const d = JSON.parse(m.data); \
    if (d.kind === 'episode' && window.states === null) window.states = []; \
    else if (d.kind === 'frame' && window.states && !window.ended) { \
    window.states.push(d.state); window.ended = d.status !== 'running'; } }; return true;";

#[test]
#[ignore]
fn the_page_draws_takes_a_push_and_trains_a_model_that_plays() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["serve", "--bind", "127.0.0.1:0"])
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(server.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let _server = Killed(server);
    let base = line
        .split_whitespace()
        .nth(2)
        .unwrap()
        .trim_end_matches('/')
        .to_string();

    let browser = Browser::start();
    browser.open(&format!(
        "{base}/#task=cartpole&model=dqn-cartpole-v1&seed=5"
    ));
    browser.until("return frame !== null && frame.step > 3", "frames");
    // The canvas shows the cart: its colour, read back from the pixels around the centre.
    let cart = browser.run(
        "const c = document.getElementById('view'); const g = c.getContext('2d'); \
         const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0; \
         for (let i = 0; i < d.length; i += 4) if (d[i] === 0x34 && d[i+1] === 0x49 && d[i+2] === 0x5e) n++; \
         return n;",
    );
    assert!(cart.as_u64().unwrap() > 1000, "cart pixels: {cart}");

    // The same seed twice: untouched, then with the push key after a few frames.
    let states = |push: bool| -> Vec<Value> {
        browser.run(RECORD);
        browser.run("send({cmd: 'reset', seed: 5}); return true;");
        if push {
            browser.until(
                "return window.states && window.states.length >= 8",
                "8 frames",
            );
            browser.key("\u{E014}"); // ArrowRight: with a model playing, a push
        }
        browser.until("return window.states && (window.states.length >= 60 || window.ended) && window.states", "60 frames")
            .as_array()
            .unwrap()
            .clone()
    };
    let plain = states(false);
    let pushed = states(true);
    assert_eq!(plain[..8], pushed[..8], "the same seed, the same start");
    let n = plain.len().min(pushed.len());
    assert!(n > 8);
    assert_ne!(plain[..n], pushed[..n], "the push changed the episode");

    // Train from the page: the run ends solved and its model then plays.
    browser.click("#train");
    browser.until(
        "return shownCurve && shownCurve.episodes.length > 0 && document.getElementById('runname').textContent.includes('finished')",
        "the run to finish",
    );
    let runs = browser.run("return document.getElementById('runs').textContent;");
    assert!(
        runs.as_str()
            .unwrap()
            .contains("cartpole-dqn-1: finished, solved"),
        "{runs}"
    );
    browser.until(
        "return !document.getElementById('playrun').disabled",
        "its model",
    );
    browser.click("#playrun");
    browser.until(
        "return episode && episode.model === 'run:cartpole-dqn-1'",
        "its model to play",
    );
    browser.until("return frame && frame.step > 20", "its frames");

    // A longer run, Acrobot's: its curve gains points while it trains.
    browser.run("document.getElementById('task').value = 'acrobot'; chooseTask(); return true;");
    browser.click("#train");
    let first = browser.until(
        "return shownCurve && document.getElementById('runname').textContent.includes('acrobot-dqn-1') \
         && shownCurve.episodes.length",
        "the first points",
    );
    browser.until(
        &format!("return shownCurve.episodes.length > {first}"),
        "more points while it trains",
    );
    // Its stop button ends it, and it is listed as stopped.
    browser.until(
        "return !document.getElementById('stoprun').disabled",
        "the stop button",
    );
    browser.click("#stoprun");
    browser.until(
        "return document.getElementById('runs').textContent.includes('acrobot-dqn-1: stopped')",
        "the run to stop",
    );

    // The pendulum, swung up by its controller's continuous torque, is drawn: its rod's colour.
    browser.run(
        "document.getElementById('task').value = 'pendulum'; chooseTask(); \
         send({cmd: 'play', task: 'pendulum', model: 'energy-pendulum', seed: 3}); return true;",
    );
    browser.until(
        "return episode && episode.task === 'pendulum' && frame && frame.step > 5",
        "pendulum frames",
    );
    let rod = browser.run(
        "const c = document.getElementById('view'); const g = c.getContext('2d'); \
         const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0; \
         for (let i = 0; i < d.length; i += 4) if (d[i] === 0xc0 && d[i+1] === 0x79 && d[i+2] === 0x2b) n++; \
         return n;",
    );
    assert!(rod.as_u64().unwrap() > 500, "rod pixels: {rod}");

    // Without a model the pendulum's page shows a slider that holds its continuous torque, and
    // the frames step with what it holds.
    browser.run("document.getElementById('model').value = ''; play(); return true;");
    browser.until(
        "return episode && !episode.model && !document.getElementById('holdbox').hidden",
        "the hold slider",
    );
    browser.run(
        "const h = document.getElementById('hold'); h.value = '1.5'; \
         h.dispatchEvent(new Event('input')); return true;",
    );
    browser.until(
        "return frame && frame.value === 1.5 && document.getElementById('stats').textContent.includes('action 1.500')",
        "frames holding 1.5",
    );
}
