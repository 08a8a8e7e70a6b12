//! Runs a target's cases in a child process — the test binary itself, re-started with
//! `LEMO_FUZZ_CHILD` set — under a memory cap (`ulimit -v`, i.e. `RLIMIT_AS`, of
//! [`MEMORY_CAP_BYTES`]), so that an allocation abort, a stack overflow or a kill is observed and
//! counted instead of ending the test run. The child records its progress after every case; a
//! child that dies is re-started after the case it died on, and one that makes no progress for
//! [`HANG_SECONDS`] is killed and counted as a hang. Failing cases are kept under
//! `<work>/failures/<target>-<case>/` to be replayed.
//!
//! The number of cases is fixed (deterministic: case `k` of a target always gets the same input)
//! unless `LEMO_FUZZ_SECONDS` gives a time budget (`cargo xtask fuzz --seconds N`), which is split
//! evenly over the targets.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use lemo_testkit::Rng;

use crate::seeds::Seeds;
use crate::targets::{TARGETS, Target, Verdict, judge};

/// The address-space cap of a child (2 GiB): no fuzz case may need more.
pub const MEMORY_CAP_BYTES: u64 = 2 << 30;
/// A case that makes no progress for this long is a hang.
pub const HANG_SECONDS: u64 = 60;
/// The most failing cases kept per target.
const KEEP_FAILURES: usize = 5;

const ENV_CHILD: &str = "LEMO_FUZZ_CHILD";
const ENV_START: &str = "LEMO_FUZZ_START";
const ENV_CASES: &str = "LEMO_FUZZ_CASES";
const ENV_DEADLINE: &str = "LEMO_FUZZ_DEADLINE";
/// The time budget of all targets together, in seconds (set by `cargo xtask fuzz`).
pub const ENV_SECONDS: &str = "LEMO_FUZZ_SECONDS";

/// Outcome counts of one target (the classes of docs/reliability.md).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    pub target: String,
    pub tried: u64,
    /// Results that passed the target's checks.
    pub accepted: u64,
    /// Errors naming the file.
    pub refused: u64,
    /// Errors that do not name the file.
    pub unclear: u64,
    /// Results that fail the target's checks (silent wrong results).
    pub wrong: u64,
    pub panic: u64,
    /// Children that died (allocation abort under the cap, stack overflow, signal).
    pub crash: u64,
    pub hang: u64,
    /// The slowest case, milliseconds.
    pub slowest_ms: u64,
    /// One line per kept failure: its class, its folder and the message.
    pub failures: Vec<String>,
}

impl Summary {
    /// Whether no case failed.
    pub fn clean(&self) -> bool {
        self.unclear + self.wrong + self.panic + self.crash + self.hang == 0
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "target": self.target, "tried": self.tried, "accepted": self.accepted,
            "refused": self.refused, "unclear": self.unclear, "wrong": self.wrong,
            "panic": self.panic, "crash": self.crash, "hang": self.hang,
            "slowest_ms": self.slowest_ms, "failures": self.failures,
        })
    }

    fn from_json(v: &serde_json::Value) -> Summary {
        let n = |k: &str| v.get(k).and_then(serde_json::Value::as_u64).unwrap_or(0);
        Summary {
            target: v
                .get("target")
                .and_then(|t| t.as_str())
                .unwrap_or("")
                .into(),
            tried: n("tried"),
            accepted: n("accepted"),
            refused: n("refused"),
            unclear: n("unclear"),
            wrong: n("wrong"),
            panic: n("panic"),
            crash: n("crash"),
            hang: n("hang"),
            slowest_ms: n("slowest_ms"),
            failures: v
                .get("failures")
                .and_then(|f| f.as_array())
                .map(|a| {
                    a.iter()
                        .filter_map(|x| x.as_str().map(str::to_string))
                        .collect()
                })
                .unwrap_or_default(),
        }
    }

    /// One line: `target: tried N, accepted …`.
    pub fn line(&self) -> String {
        format!(
            "{}: tried {}, accepted {}, clear error {}, unclear error {}, silent wrong {}, panic {}, crash {}, hang {} (slowest case {} ms)",
            self.target,
            self.tried,
            self.accepted,
            self.refused,
            self.unclear,
            self.wrong,
            self.panic,
            self.crash,
            self.hang,
            self.slowest_ms
        )
    }
}

/// The generator of case `k` of `target`.
fn case_rng(target: &str, k: u64) -> Rng {
    let h = target.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    Rng(h ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

fn now_secs() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn env_u64(key: &str) -> Option<u64> {
    std::env::var(key).ok().and_then(|v| v.parse().ok())
}

/// The fuzz test of `target`: `cases` cases (or the time budget of [`ENV_SECONDS`]), each child
/// under the memory cap; `work` holds the children's files and the kept failures. Returns the
/// counts; in the child itself, runs the cases and returns `None`.
pub fn fuzz_test(test_name: &str, target: &str, cases: u64, work: &Path) -> Option<Summary> {
    fuzz_test_with_hang(test_name, target, cases, work, HANG_SECONDS)
}

/// [`fuzz_test`] with another hang limit (the harness's own test uses a short one).
pub fn fuzz_test_with_hang(
    test_name: &str,
    target: &str,
    cases: u64,
    work: &Path,
    hang_after: u64,
) -> Option<Summary> {
    let t = crate::targets::target(target).unwrap_or_else(|| panic!("no fuzz target `{target}`"));
    let dir = work.join(target);
    if std::env::var(ENV_CHILD).ok().as_deref() == Some(target) {
        child(t, &dir);
        return None;
    }
    // the time budget is split over the parser targets; the harness's self-test (not one of
    // them) always runs its fixed cases, whose outcomes it checks one by one
    let budget = std::env::var(ENV_SECONDS)
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|_| TARGETS.iter().any(|x| x.name == t.name))
        .map(|s| now_secs() + s / TARGETS.len() as f64);
    Some(parent(test_name, t, (cases, hang_after), budget, &dir))
}

/// The state file a child keeps: counts so far, and the case it runs.
fn state_path(dir: &Path) -> PathBuf {
    dir.join("state.json")
}

fn read_state(dir: &Path) -> (Summary, Option<u64>) {
    let v: serde_json::Value = std::fs::read_to_string(state_path(dir))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default();
    (
        Summary::from_json(&v["summary"]),
        v.get("running").and_then(serde_json::Value::as_u64),
    )
}

fn write_state(dir: &Path, s: &Summary, running: Option<u64>) {
    let v = serde_json::json!({"summary": s.to_json(), "running": running});
    let _ = std::fs::write(state_path(dir), v.to_string());
}

/// Copies the case folder to `failures/<target>-<k>` (at most [`KEEP_FAILURES`] per target)
/// and records the failure.
fn keep_failure(dir: &Path, s: &mut Summary, k: u64, class: &str, message: &str) {
    if s.failures.len() >= KEEP_FAILURES {
        return;
    }
    let kept = dir
        .parent()
        .unwrap_or(dir)
        .join("failures")
        .join(format!("{}-{k}", s.target));
    let _ = std::fs::create_dir_all(&kept);
    if let Ok(rd) = std::fs::read_dir(dir.join("case")) {
        for e in rd.flatten() {
            let _ = std::fs::copy(e.path(), kept.join(e.file_name()));
        }
    }
    let short: String = message.chars().take(300).collect();
    s.failures
        .push(format!("{class} at case {k} ({}): {short}", kept.display()));
}

static PANIC_MESSAGE: Mutex<Option<String>> = Mutex::new(None);

/// The child: runs cases from `LEMO_FUZZ_START` until `LEMO_FUZZ_CASES` or the deadline.
fn child(t: &Target, dir: &Path) {
    std::panic::set_hook(Box::new(|info| {
        if let Ok(mut m) = PANIC_MESSAGE.lock() {
            *m = Some(info.to_string());
        }
    }));
    let seeds = Seeds::build(&dir.join("seeds"));
    let (mut s, _) = read_state(dir);
    s.target = t.name.to_string();
    let start = env_u64(ENV_START).unwrap_or(0);
    let end = env_u64(ENV_CASES).unwrap_or(u64::MAX);
    let deadline: Option<f64> = std::env::var(ENV_DEADLINE)
        .ok()
        .and_then(|d| d.parse().ok());
    let case_dir = dir.join("case");
    for k in start..end {
        if deadline.is_some_and(|d| now_secs() > d) {
            break;
        }
        let case = (t.generate)(&seeds, &mut case_rng(t.name, k));
        let _ = std::fs::remove_dir_all(&case_dir);
        let _ = std::fs::create_dir_all(&case_dir);
        for (name, bytes) in &case {
            let _ = std::fs::write(case_dir.join(name), bytes);
        }
        let _ = std::fs::write(case_dir.join("case_number"), k.to_string());
        write_state(dir, &s, Some(k));
        let started = Instant::now();
        let outcome =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (t.run)(&case_dir, &seeds)));
        s.slowest_ms = s.slowest_ms.max(started.elapsed().as_millis() as u64);
        s.tried += 1;
        match outcome.map(|o| judge(&case, o)) {
            Ok(Verdict::Accepted) => s.accepted += 1,
            Ok(Verdict::Refused(_)) => s.refused += 1,
            Ok(Verdict::Unclear(m)) => {
                s.unclear += 1;
                keep_failure(dir, &mut s, k, "unclear error", &m);
            }
            Ok(Verdict::Wrong(m)) => {
                s.wrong += 1;
                keep_failure(dir, &mut s, k, "silent wrong result", &m);
            }
            Err(_) => {
                s.panic += 1;
                let m = PANIC_MESSAGE.lock().ok().and_then(|mut m| m.take());
                keep_failure(dir, &mut s, k, "panic", &m.unwrap_or_default());
            }
        }
        write_state(dir, &s, None);
    }
}

/// The parent: starts children until the cases (or the budget) are done, counting deaths and
/// hangs.
fn parent(
    test_name: &str,
    t: &Target,
    (cases, hang_after): (u64, u64),
    deadline: Option<f64>,
    dir: &Path,
) -> Summary {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let exe = std::env::current_exe().unwrap_or_else(|e| panic!("current exe: {e}"));
    let mut next = 0u64;
    loop {
        let mut c = Command::new("sh");
        c.arg("-c")
            .arg(format!(
                "ulimit -v {} && exec \"$0\" \"$@\"",
                MEMORY_CAP_BYTES / 1024
            ))
            .arg(&exe)
            .args(["--exact", test_name, "--nocapture", "--test-threads", "1"])
            .env(ENV_CHILD, t.name)
            .env(ENV_START, next.to_string())
            .stdout(Stdio::null())
            .stderr(
                std::fs::File::create(dir.join("stderr.txt"))
                    .map_or_else(|_| Stdio::null(), Stdio::from),
            );
        match deadline {
            Some(d) => c.env(ENV_DEADLINE, d.to_string()),
            None => c.env(ENV_CASES, cases.to_string()),
        };
        let mut child = c
            .spawn()
            .unwrap_or_else(|e| panic!("starting the fuzz child: {e}"));
        let mut last: (Option<u64>, Instant) = (None, Instant::now());
        let status = loop {
            if let Ok(Some(st)) = child.try_wait() {
                break Some(st);
            }
            let (_, running) = read_state(dir);
            if running != last.0 {
                last = (running, Instant::now());
            } else if running.is_some() && last.1.elapsed() > Duration::from_secs(hang_after) {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        let (mut s, running) = read_state(dir);
        s.target = t.name.to_string();
        let Some(k) = running else {
            if status.is_some_and(|st| !st.success()) {
                let err = std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
                panic!(
                    "the fuzz child of `{}` failed outside a case:\n{err}",
                    t.name
                );
            }
            return s;
        };
        // the child died in case k (or was killed as hanging)
        s.tried += 1;
        let err = std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
        let tail: String = err.lines().rev().take(3).collect::<Vec<_>>().join(" | ");
        if status.is_none() {
            s.hang += 1;
            keep_failure(
                dir,
                &mut s,
                k,
                "hang",
                &format!("no progress for {hang_after} s"),
            );
        } else {
            s.crash += 1;
            keep_failure(dir, &mut s, k, "crash", &format!("{status:?}: {tail}"));
        }
        write_state(dir, &s, None);
        next = k + 1;
        if next >= cases && deadline.is_none() {
            return s;
        }
    }
}

/// The totals of several summaries (for reports).
pub fn totals(all: &[Summary]) -> BTreeMap<&'static str, u64> {
    let mut t = BTreeMap::new();
    for s in all {
        for (k, v) in [
            ("tried", s.tried),
            ("accepted", s.accepted),
            ("clear error", s.refused),
            ("unclear error", s.unclear),
            ("silent wrong", s.wrong),
            ("panic", s.panic),
            ("crash", s.crash),
            ("hang", s.hang),
        ] {
            *t.entry(k).or_insert(0) += v;
        }
    }
    t
}

/// Writes a summary as `<work>/<target>.summary.json` (read by `cargo xtask fuzz`).
pub fn write_summary(work: &Path, s: &Summary) {
    let _ = std::fs::write(
        work.join(format!("{}.summary.json", s.target)),
        s.to_json().to_string(),
    );
}
