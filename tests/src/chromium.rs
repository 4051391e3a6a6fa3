//! Headless Chromium driven over its DevTools protocol, for the tests of
//! what a person does in the report (zoom, read a value off a plot).
//!
//! The protocol runs over `--remote-debugging-pipe`: Chromium reads
//! commands on its fd 3 and writes answers and events on its fd 4, each
//! message JSON ended by a NUL byte. No port, no WebSocket, no crate: the
//! client is the pipe and `serde_json`.

use std::io::{BufRead, BufReader, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

/// The Chromium of this machine (`chromium`, else `chromium-browser`);
/// none when neither runs, which fails where `MILL_REQUIRE_CHROMIUM` is set
/// (CI installs it) and is a skip, said on stderr, elsewhere.
pub fn find() -> Option<&'static str> {
    let chromium = ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success()));
    if chromium.is_none() {
        assert!(
            std::env::var_os("MILL_REQUIRE_CHROMIUM").is_none(),
            "chromium is required here (apt-get install chromium)"
        );
        eprintln!("skipped: chromium is not installed (CI installs it)");
    }
    chromium
}

/// A headless Chromium and one page in it; killed when dropped.
pub struct Page {
    child: Child,
    commands: std::io::PipeWriter,
    answers: BufReader<std::io::PipeReader>,
    session: String,
    next_id: u64,
    /// Chromium's stderr, for the message when it exits.
    log: std::path::PathBuf,
    /// The page's console calls and uncaught exceptions, as the protocol gave them.
    pub console: Vec<Value>,
}

/// How long a command may take to be answered.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(60);

impl Page {
    /// Starts `chromium` headless with a window of `width`×`height` and
    /// opens `url` in it, the console recorded from the start.
    pub fn open(chromium: &str, profile: &Path, url: &str, (width, height): (u32, u32)) -> Self {
        let (their_commands, commands) = std::io::pipe().unwrap();
        let (answers, their_answers) = std::io::pipe().unwrap();
        let (cmd_fd, answer_fd) = (their_commands.as_raw_fd(), their_answers.as_raw_fd());
        let mut command = Command::new(chromium);
        command
            .args(["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-quic"])
            .args(["--disable-background-networking", "--disable-component-update", "--disable-sync"])
            .arg("--remote-debugging-pipe")
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg(format!("--window-size={width},{height}"))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(profile.join("chromium.log")).unwrap());
        // SAFETY: fcntl(2), dup2(2) and close(2) only, async-signal-safe,
        // between fork and exec. Each end is first copied above fd 9: the
        // pipe's own fds may be 3 or 4 (a dup2 onto itself would keep its
        // close-on-exec), or the other's target. The copies at 3 and 4 are
        // not close-on-exec.
        unsafe {
            command.pre_exec(move || {
                let high =
                    [libc::fcntl(cmd_fd, libc::F_DUPFD_CLOEXEC, 10), libc::fcntl(answer_fd, libc::F_DUPFD_CLOEXEC, 10)];
                for (from, to) in high.into_iter().zip([3, 4]) {
                    if from < 0 || libc::dup2(from, to) < 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                Ok(())
            });
        }
        let child = command.spawn().unwrap_or_else(|e| panic!("{chromium}: {e}"));
        // Chromium's ends live in it now: ours closed, an exit is an end of file here.
        drop::<[OwnedFd; 2]>([their_commands.into(), their_answers.into()]);
        let mut page = Self {
            child,
            commands,
            answers: BufReader::new(answers),
            session: String::new(),
            next_id: 0,
            log: profile.join("chromium.log"),
            console: Vec::new(),
        };
        let target = page.call("Target.createTarget", json!({ "url": "about:blank" }));
        let attached = page.call("Target.attachToTarget", json!({ "targetId": target["targetId"], "flatten": true }));
        page.session = attached["sessionId"].as_str().unwrap().to_owned();
        page.call("Runtime.enable", json!({}));
        page.call("Page.enable", json!({}));
        page.call("Page.navigate", json!({ "url": url }));
        page
    }

    /// Sends `method` to the page (to the browser before a page is attached)
    /// and returns its result; panics on an error or no answer.
    pub fn call(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut message = json!({ "id": id, "method": method, "params": params });
        if !self.session.is_empty() {
            message["sessionId"] = Value::from(self.session.clone());
        }
        let mut bytes = serde_json::to_vec(&message).unwrap();
        bytes.push(0);
        self.commands.write_all(&bytes).unwrap();
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        loop {
            assert!(Instant::now() < deadline, "{method}: no answer in {ANSWER_TIMEOUT:?}");
            let mut raw = Vec::new();
            let n = self.answers.read_until(0, &mut raw).unwrap();
            if n == 0 {
                let log = std::fs::read_to_string(&self.log).unwrap_or_default();
                panic!("{method}: chromium closed its pipe ({:?}); its stderr:\n{log}", self.child.try_wait());
            }
            raw.pop();
            let answer: Value = serde_json::from_slice(&raw).unwrap();
            match answer["method"].as_str() {
                Some("Runtime.consoleAPICalled" | "Runtime.exceptionThrown") => self.console.push(answer),
                _ if answer["id"] == id => {
                    assert!(answer["error"].is_null(), "{method}: {}", answer["error"]);
                    return answer["result"].clone();
                }
                _ => {}
            }
        }
    }

    /// The value of the JavaScript `expression` in the page (JSON); panics
    /// on an exception.
    pub fn eval(&mut self, expression: &str) -> Value {
        let r = self.call("Runtime.evaluate", json!({ "expression": expression, "returnByValue": true }));
        assert!(r["exceptionDetails"].is_null(), "{expression}: {}", r["exceptionDetails"]);
        r["result"]["value"].clone()
    }

    /// Waits until `expression` is true in the page (polling it), for at
    /// most `timeout`; panics with the console otherwise.
    pub fn wait_for(&mut self, expression: &str, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while self.eval(expression) != Value::Bool(true) {
            assert!(Instant::now() < deadline, "{expression}: not true in {timeout:?}; console {:#?}", self.console);
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// A mouse event of `kind` (`mousePressed`, `mouseMoved`, `mouseReleased`)
    /// at (x, y) in the viewport's CSS pixels, of the left button; a move
    /// with `held` drags (the button down).
    pub fn mouse(&mut self, kind: &str, (x, y): (f64, f64), held: bool) {
        let pressing = kind != "mouseMoved";
        let button = if pressing || held { "left" } else { "none" };
        self.call(
            "Input.dispatchMouseEvent",
            json!({
                "type": kind, "x": x, "y": y, "button": button,
                "buttons": i32::from(held || kind == "mousePressed"),
                "clickCount": i32::from(pressing),
            }),
        );
    }

    /// A double click at (x, y): a press and a release with a click count
    /// of 1, then of 2 (what makes the page's `dblclick`).
    pub fn double_click(&mut self, (x, y): (f64, f64)) {
        for count in [1, 2] {
            for kind in ["mousePressed", "mouseReleased"] {
                self.call(
                    "Input.dispatchMouseEvent",
                    json!({ "type": kind, "x": x, "y": y, "button": "left", "buttons": i32::from(kind == "mousePressed"), "clickCount": count }),
                );
            }
        }
    }
}

impl Drop for Page {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
