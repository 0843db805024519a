//! Nothing lost on an interrupt: the library's cancel flag keeps whole passes
//! only, and the binary, on SIGINT or SIGTERM, writes what it has (saying how
//! many samples it holds) and exits 128 + the signal; a second signal ends it
//! at once.
//!
//! Signals are sent with the `kill` command. Where a test must know the
//! process is ready for them, it reads `SigCgt` (caught signals) and `SigPnd`
//! / `ShdPnd` (pending ones) in `/proc/PID/status` rather than sleeping.

mod common;

use hemi::render::StopReason;
use hemi::render::{render, Cancel, NoProgress, PreparedScene, Progress, RenderSettings};
use hemi::scene::builtin;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

const SIGINT: u32 = 2;
const SIGTERM: u32 = 15;

fn settings(spp: u32, cancel: &Cancel) -> RenderSettings {
    RenderSettings {
        width: 24,
        height: 16,
        spp,
        cancel: cancel.clone(),
        ..RenderSettings::default()
    }
}

/// Asserts two accumulators hold the same samples. Pass boundaries group the
/// f64 sums differently, so they agree to rounding (relative 1e-12), not bit
/// for bit; one sample more or less in a pixel changes its sum by about 1/spp.
fn assert_same_samples(a: &hemi::accum::Accumulator, b: &hemi::accum::Accumulator, what: &str) {
    assert_eq!(a.spp, b.spp, "{what}");
    let pairs = a
        .sum
        .iter()
        .zip(&b.sum)
        .chain(a.sum_sq.iter().zip(&b.sum_sq));
    for (i, (x, y)) in pairs.enumerate() {
        for c in 0..3 {
            let tol = 1e-12 * x[c].abs().max(y[c].abs());
            assert!(
                (x[c] - y[c]).abs() <= tol,
                "{what}: value {i}.{c} differs: {} vs {}",
                x[c],
                y[c]
            );
        }
    }
}

/// Cancels after the `after`-th pass.
struct CancelAfter {
    cancel: Cancel,
    after: u32,
    passes: u32,
}

impl Progress for CancelAfter {
    fn update(&mut self, _: u32, _: u32, _: Duration) {
        self.passes += 1;
        if self.passes == self.after {
            self.cancel.cancel();
        }
    }
}

#[test]
fn cancelled_render_equals_an_uninterrupted_one_of_the_same_spp() {
    let ps = PreparedScene::new(builtin::by_name("cornell").unwrap());
    let cancel = Cancel::new();
    let mut p = CancelAfter {
        cancel: cancel.clone(),
        after: 3,
        passes: 0,
    };
    let (acc, report) = render(&ps, &settings(1_000_000, &cancel), &mut p).unwrap();
    assert_eq!(report.stop_reason, StopReason::Interrupted);
    assert_eq!(p.passes, 3, "no pass after the cancel");
    assert!(acc.spp >= 3 && acc.spp < 1_000_000, "{}", acc.spp);
    assert_eq!(report.spp, acc.spp);
    // Samples depend only on (pixel, sample, seed): a consistent cut is
    // bit-identical to rendering exactly that many samples.
    let (clean, r) = render(&ps, &settings(acc.spp, &Cancel::new()), &mut NoProgress).unwrap();
    assert_eq!(r.stop_reason, StopReason::SppReached);
    assert_same_samples(&acc, &clean, "cancel after 3 passes");
}

#[test]
fn cancel_from_another_thread_mid_pass_keeps_whole_passes() {
    let ps = PreparedScene::new(builtin::by_name("cornell").unwrap());
    // Cancel at several moments; wherever it lands (between tiles of a pass,
    // or between passes), the result is a whole number of passes.
    for delay_ms in [0u64, 5, 30, 120] {
        let cancel = Cancel::new();
        let s = RenderSettings {
            width: 96,
            height: 64,
            ..settings(1_000_000, &cancel)
        };
        let c2 = cancel.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(delay_ms));
            c2.cancel();
        });
        let (acc, report) = render(&ps, &s, &mut NoProgress).unwrap();
        t.join().unwrap();
        assert_eq!(report.stop_reason, StopReason::Interrupted);
        if acc.spp == 0 {
            assert!(
                acc.sum.iter().flatten().all(|&v| v == 0.0),
                "a cut pass leaked"
            );
            continue;
        }
        let clean = render(
            &ps,
            &RenderSettings {
                spp: acc.spp,
                cancel: Cancel::new(),
                ..s.clone()
            },
            &mut NoProgress,
        )
        .unwrap()
        .0;
        assert_same_samples(&acc, &clean, &format!("cancel after {delay_ms} ms"));
    }
}

#[test]
fn cancel_before_start_renders_nothing() {
    let ps = PreparedScene::new(builtin::by_name("cornell").unwrap());
    let cancel = Cancel::new();
    cancel.cancel();
    let (acc, report) = render(&ps, &settings(16, &cancel), &mut NoProgress).unwrap();
    assert_eq!((acc.spp, report.stop_reason), (0, StopReason::Interrupted));
}

// ------------------------------------------------------------ the binary

fn kill(pid: u32, sig: u32) {
    let st = Command::new("kill")
        .args([format!("-{sig}"), pid.to_string()])
        .status()
        .expect("run kill");
    assert!(st.success(), "kill -{sig} {pid}");
}

fn proc_status_mask(pid: u32, field: &str) -> u64 {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    text.lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        .unwrap_or(0)
}

/// Waits until `pid` catches SIGINT and SIGTERM (its handlers are installed).
fn wait_for_handlers(pid: u32) {
    let want = (1 << (SIGINT - 1)) | (1 << (SIGTERM - 1));
    let start = Instant::now();
    while proc_status_mask(pid, "SigCgt:") & want != want {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no signal handlers"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Waits until no signal is pending for `pid` (the last one was handled), so
/// the next one is not merged with it.
fn wait_until_delivered(pid: u32) {
    let start = Instant::now();
    while proc_status_mask(pid, "SigPnd:") | proc_status_mask(pid, "ShdPnd:") != 0 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "signal never delivered"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    // The handler runs when the thread is next scheduled; give it that chance.
    std::thread::sleep(Duration::from_millis(50));
}

fn wait_with_timeout(child: &mut Child, limit: Duration) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("hemi did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_hemi"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn hemi")
}

/// Renders a target it cannot reach, signals it after the first progress
/// line, and checks the partial image it writes.
fn interrupt_a_render(sig: u32, name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let pfm = dir.path().join("a.pfm").display().to_string();
    let png = dir.path().join("a.png").display().to_string();
    let mut child = spawn(&[
        "render", "--spp", "1000000", "--width", "64", "--height", "48", "--json", "-o", &pfm,
        "-o", &png,
    ]);
    let pid = child.id();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    err.read_line(&mut first).unwrap();
    assert!(
        first.contains("spp after"),
        "first progress line: {first:?}"
    );
    kill(pid, sig);
    let st = wait_with_timeout(&mut child, Duration::from_secs(60));
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let mut out = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().unwrap(), &mut out).unwrap();
    assert_eq!(st.code(), Some(128 + sig as i32), "{first}{rest}");
    assert!(!rest.contains("panicked"), "{rest}");

    let j: serde_json::Value = serde_json::from_str(&out).expect("the JSON report");
    assert_eq!(j["stop_reason"], "interrupted");
    let spp = j["spp"].as_u64().unwrap();
    assert!((1..1_000_000).contains(&spp), "{spp}");
    let line = rest
        .lines()
        .find(|l| l.contains("interrupted by"))
        .unwrap_or_else(|| panic!("no interrupt line: {rest}"));
    assert!(
        line.contains(&format!(
            "interrupted by {name}: wrote {spp} spp of 1000000"
        )),
        "{line}"
    );
    // Complete images, and nothing else in the folder.
    assert_eq!(common::files_in(dir.path()), vec!["a.pfm", "a.png"]);
    let (w, h, px) = hemi::image_io::read_pfm(Path::new(&pfm)).unwrap();
    assert_eq!((w, h), (64, 48));
    assert!(px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
    assert!(px.iter().flatten().any(|&v| v > 0.0), "an image, not zeros");
    let img = image::open(&png).expect("a complete PNG");
    assert_eq!((img.width(), img.height()), (64, 48));
}

#[test]
fn sigint_writes_the_samples_done_and_exits_130() {
    interrupt_a_render(SIGINT, "SIGINT");
}

#[test]
fn sigterm_writes_the_samples_done_and_exits_143() {
    interrupt_a_render(SIGTERM, "SIGTERM");
}

/// A scene file that is a FIFO: hemi blocks opening it (signal handlers
/// already installed) until the test writes the scene, so a signal can be
/// delivered at a known point before rendering.
struct BlockedOnScene {
    dir: tempfile::TempDir,
    fifo: std::path::PathBuf,
    out: String,
    child: Child,
}

fn blocked_on_scene() -> BlockedOnScene {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("scene.gltf");
    let st = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(st.success());
    let out = dir.path().join("out").display().to_string();
    std::fs::create_dir(&out).unwrap();
    let png = format!("{out}/a.png");
    let child = spawn(&["render", fifo.to_str().unwrap(), "--spp", "4", "-o", &png]);
    wait_for_handlers(child.id());
    BlockedOnScene {
        dir,
        fifo,
        out,
        child,
    }
}

#[test]
fn signal_before_the_first_pass_writes_nothing() {
    let mut b = blocked_on_scene();
    let pid = b.child.id();
    kill(pid, SIGINT);
    wait_until_delivered(pid);
    // Now give it the scene: it loads, sees the cancel and stops.
    let doc = common::gltf::embedded_doc(&common::gltf::TRI, &[0, 1, 2]);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(&b.fifo)
        .unwrap();
    f.write_all(&serde_json::to_vec(&doc).unwrap()).unwrap();
    drop(f);
    let st = wait_with_timeout(&mut b.child, Duration::from_secs(60));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut b.child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted by SIGINT before the first pass finished; nothing written"),
        "{err}"
    );
    assert!(common::files_in(Path::new(&b.out)).is_empty());
    drop(b.dir);
}

#[test]
fn second_signal_exits_at_once() {
    let mut b = blocked_on_scene();
    let pid = b.child.id();
    kill(pid, SIGINT);
    wait_until_delivered(pid);
    // Still blocked on the scene, so only the second signal can end it.
    assert!(
        b.child.try_wait().unwrap().is_none(),
        "one signal must not end it"
    );
    kill(pid, SIGINT);
    let st = wait_with_timeout(&mut b.child, Duration::from_secs(10));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut b.child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(common::files_in(Path::new(&b.out)).is_empty());
}
