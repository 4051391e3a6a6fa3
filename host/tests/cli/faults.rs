//! The fault table's rows of issue 25: stderr that cannot be written, a
//! folder shared by live runs, a user's files in a run folder.

use std::path::Path;
use std::process::{Command, Stdio};

use super::{bad_input, closed_pipe, libc_kill, mill};

/// A campaign of two short cases (its `run` prints its progress on stderr).
fn two_cases(dir: &Path) -> std::path::PathBuf {
    let file = dir.join("c.toml");
    std::fs::write(
        &file,
        "[campaign]\nname = \"m\"\nrun = \"simulate\"\nfields = [\"digest\"]\n\n[set]\n\"sim.duration_s\" = 0.005\n\n\
         [[cases]]\ngrid = { \"controller.velocity_gain_n_s_m\" = [1e7, 2e7] }\n",
    )
    .unwrap();
    file
}

/// The names in a folder, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn stderr_that_cannot_be_written_changes_no_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let file = two_cases(dir.path());
    let sinks: [fn() -> Stdio; 2] = [|| std::fs::File::create("/dev/full").unwrap().into(), || closed_pipe().into()];
    for (i, sink) in sinks.iter().enumerate() {
        let code = |args: &[&str]| {
            let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
                .args(args)
                .stdout(Stdio::null())
                .stderr(sink())
                .status()
                .unwrap();
            out.code()
        };
        assert_eq!(code(&["simulate", "--set", "no.such_key=1"]), Some(2), "bad input, sink {i}");
        let camp = dir.path().join(format!("camp{i}"));
        assert_eq!(code(&["campaign", "run", file.to_str().unwrap(), "--out", camp.to_str().unwrap()]), Some(0));
        let t = dir.path().join(format!("t{i}.csv"));
        let failing =
            ["simulate", "--set", "sim.model=full", "--set", "sim.duration_s=1", "--out", t.to_str().unwrap()];
        assert_eq!(code(&failing), Some(1), "a failed run, sink {i}");
    }
}

#[test]
fn a_live_runs_folder_is_refused_naming_its_pid_and_freed_when_it_ends() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("shared");
    let d = dir.to_str().unwrap();
    let mut live = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .args(["simulate", "--report", d, "--set", "sim.duration_s=3600"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The manifest is written once the folder is held.
    let t = std::time::Instant::now();
    while !dir.join(".mill-run").exists() {
        assert!(t.elapsed() < std::time::Duration::from_secs(30), "the live run never claimed its folder");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let pid = format!("pid {}", live.id());
    bad_input(&["run", "--inproc", "--set", "sim.duration_s=0.02", "--out-dir", d], &pid);
    bad_input(&["simulate", "--report", d, "--set", "sim.duration_s=0.02"], &pid);
    // A file into it from another command: the live run would replace it,
    // or list it for the next run to remove.
    let into = dir.join("trace.csv");
    bad_input(&["simulate", "--set", "sim.duration_s=0.02", "--out", into.to_str().unwrap()], &pid);
    bad_input(&["afc", "--axis", "vertical", "--sigma=0:1:3", "--out", into.to_str().unwrap()], "in use by a live run");
    // SAFETY: kill(2) on our child; no memory involved.
    unsafe { libc_kill(live.id() as i32, 2) };
    assert_eq!(live.wait().unwrap().code(), Some(130));
    // Its death lets the folder go.
    let out = mill(&["run", "--inproc", "--set", "sim.duration_s=0.02", "--out-dir", d]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(dir.join("trace-on.csv").is_file() && dir.join("index.html").is_file());
}

#[test]
fn a_users_files_in_a_folder_without_a_manifest_are_refused_and_no_symlink_is_followed() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("mine");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("summary.json"), "my summary").unwrap();
    let outside = tmp.path().join("elsewhere.html");
    std::fs::write(&outside, "not the run's").unwrap();
    std::os::unix::fs::symlink(&outside, dir.join("index.html")).unwrap();
    let d = dir.to_str().unwrap();
    bad_input(&["run", "--inproc", "--set", "sim.duration_s=0.02", "--out-dir", d], "summary.json, index.html");
    bad_input(&["simulate", "--report", d, "--set", "sim.duration_s=0.02"], "summary.json, index.html");
    assert_eq!(listing(&dir), ["index.html", "summary.json"], "nothing written");
    assert_eq!(std::fs::read_to_string(dir.join("summary.json")).unwrap(), "my summary");
    assert_eq!(std::fs::read_to_string(&outside).unwrap(), "not the run's");
    // A trace the user names may go over their own file.
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    std::fs::remove_file(dir.join("index.html")).unwrap();
    std::fs::write(dir.join("t.csv"), "old trace").unwrap();
    let t = dir.join("t.csv");
    let out = mill(&["simulate", "--out", t.to_str().unwrap(), "--report", d, "--set", "sim.duration_s=0.02"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(&t).unwrap().starts_with("t_s,"));
}

#[test]
fn an_output_that_is_one_of_the_commands_own_inputs_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = two_cases(dir.path());
    let camp = dir.path().join("camp");
    let out = mill(&["campaign", "run", file.to_str().unwrap(), "--out", camp.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan = std::fs::read_to_string(camp.join("plan.json")).unwrap();
    let c = camp.to_str().unwrap();
    bad_input(&["campaign", "merge", c, "--out", camp.join("plan.json").to_str().unwrap()], "an input of this command");
    let record = camp.join("records").join("new.csv");
    bad_input(&["campaign", "merge", c, "--out", record.to_str().unwrap()], "this command's own state");
    assert_eq!(std::fs::read_to_string(camp.join("plan.json")).unwrap(), plan);
    // The scenario, by its name or through a link.
    let sc = dir.path().join("s.toml");
    std::fs::write(&sc, "[sim]\nduration_s = 0.01\n").unwrap();
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&sc, &link).unwrap();
    for out in [&sc, &link] {
        bad_input(
            &["simulate", "--scenario", sc.to_str().unwrap(), "--out", out.to_str().unwrap()],
            "s.toml, an input",
        );
    }
    let afc = ["afc", "--axis", "vertical", "--sigma=0:1:2", "--scenario", sc.to_str().unwrap(), "--out"];
    bad_input(&[&afc[..], &[sc.to_str().unwrap()]].concat(), "an input of this command");
    assert_eq!(std::fs::read_to_string(&sc).unwrap(), "[sim]\nduration_s = 0.01\n");
}

#[test]
fn an_interrupted_fmu_leaves_no_temporary() {
    // SIGTERM, and signals whose default is to end the process (USR1, ALRM).
    for signal in [15, 10, 14] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.fmu");
        let scratch = dir.path().join("tmp");
        std::fs::create_dir(&scratch).unwrap();
        // A library of some megabytes (this binary): the archive takes a while to deflate.
        let mut fmu = Command::new(env!("CARGO_BIN_EXE_mill-host"))
            .args(["fmu", "--out", out.to_str().unwrap()])
            .env("MILL_FMU_LIBRARY", env!("CARGO_BIN_EXE_mill-host"))
            .env("TMPDIR", &scratch)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let tmp = dir.path().join(format!(".x.fmu.tmp-{}", fmu.id()));
        let t = std::time::Instant::now();
        while !tmp.exists() {
            assert!(fmu.try_wait().unwrap().is_none(), "the archive was written before its temporary was seen");
            assert!(t.elapsed() < std::time::Duration::from_secs(60));
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        // SAFETY: kill(2) on our child; no memory involved.
        unsafe { libc_kill(fmu.id() as i32, signal) };
        assert_eq!(fmu.wait().unwrap().code(), Some(130), "signal {signal}");
        assert_eq!(listing(dir.path()), ["tmp"], "signal {signal}: no temporary, no archive");
        assert!(listing(&scratch).is_empty(), "signal {signal}: strip's output removed too");
    }
}

#[test]
fn a_full_dev_shm_is_named_with_the_room_needed_and_the_firmware_not_blamed() {
    // A small /dev/shm of its own: a mount namespace (root, or skipped).
    if !Command::new("unshare").args(["-m", "true"]).status().is_ok_and(|s| s.success()) {
        eprintln!("skipped: no mount namespace here (unshare -m needs root)");
        return;
    }
    let exe = env!("CARGO_BIN_EXE_mill-host");
    let run = |size: &str| {
        let script = format!(
            "mount -t tmpfs -o size={size} tmpfs /dev/shm && {exe} simulate --link ipc --set sim.duration_s=0.05 >/dev/null; \
             code=$?; echo \"left $(ls /dev/shm | grep -vc global_mgmt)\"; exit $code"
        );
        let out = Command::new("unshare").args(["-m", "sh", "-c", &script]).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    for size in ["32k", "48k"] {
        let (code, err, left) = run(size);
        assert_eq!(code, Some(2), "{size}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{size}: one line: {err}");
        assert!(err.contains("/dev/shm is full") && err.contains("needs 56 KiB"), "{size}: {err}");
        assert!(!err.contains("mill-firmware"), "{size}: the firmware is not blamed: {err}");
        assert_eq!(left.trim(), "left 0", "{size}: nothing left behind");
    }
    // Room enough: the run goes.
    let (code, err, _) = run("64k");
    assert_eq!(code, Some(0), "{err}");
    // Mounted read-only: named as such, exit 2 (iceoryx2 had said only
    // "UnableToGenerateUniqueNodeId", exit 1).
    let (code, err, _) = run("64k,ro");
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("/dev/shm is mounted read-only") && err.trim_end().lines().count() == 1, "{err}");
}

/// A campaign file of `body` after its header (name "m", run simulate).
fn campaign(dir: &Path, fields: &str, body: &str) -> std::path::PathBuf {
    let file = dir.join("m.toml");
    let head = format!("[campaign]\nname = \"m\"\nrun = \"simulate\"\nfields = [{fields}]\n");
    std::fs::write(&file, format!("{head}{body}")).unwrap();
    file
}

#[test]
fn messages_and_exits_point_at_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    // A legal name whose temporary would not be: refused before the run, exit 2.
    let long = dir.path().join("t".repeat(250));
    bad_input(
        &["simulate", "--set", "sim.duration_s=0.01", "--out", long.to_str().unwrap()],
        "too long for its temporary",
    );
    let grid = "\n[set]\n\"sim.duration_s\" = 0.005\n\n[[cases]]\ngrid = { \"controller.velocity_gain_n_s_m\" = [1e7, 2e7] }\n";
    let f = campaign(dir.path(), "\"digest\", \"digest\"", grid);
    bad_input(&["campaign", "plan", f.to_str().unwrap()], "\"digest\" is named twice");
    let f = campaign(dir.path(), "\"digest\"", &format!("base = \"nope.toml\"\n{grid}"));
    let out = mill(&["campaign", "plan", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("base: ") && !err.contains("[set]"), "{err}");
    // A file where the records go: named, and no plan left behind.
    let f = campaign(dir.path(), "\"digest\"", grid);
    let camp = dir.path().join("camp");
    std::fs::create_dir(&camp).unwrap();
    std::fs::write(camp.join("records"), "").unwrap();
    let c = camp.to_str().unwrap();
    bad_input(&["campaign", "run", f.to_str().unwrap(), "--out", c], "records: not a folder");
    assert!(!camp.join("plan.json").exists());
    std::fs::remove_file(camp.join("records")).unwrap();
    let out = mill(&["campaign", "run", f.to_str().unwrap(), "--out", c]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The same campaign with other cases: the cause, not the name twice.
    let f = campaign(dir.path(), "\"digest\"", &grid.replace("0.005", "0.006"));
    bad_input(&["campaign", "run", f.to_str().unwrap(), "--out", c], "its cases have changed since");
    // The campaign file where its folder keeps the plan: named so, not "unreadable plan".
    let inside = dir.path().join("inside");
    std::fs::create_dir(&inside).unwrap();
    std::fs::copy(&f, inside.join("plan.json")).unwrap();
    let plan = inside.join("plan.json");
    bad_input(
        &["campaign", "run", plan.to_str().unwrap(), "--out", inside.to_str().unwrap()],
        "is the plan file of --out",
    );
    // A name with a trailing slash is a folder's to the system: refused
    // before the run (it had failed after it, exit 1).
    bad_input(&["simulate", "--set", "sim.duration_s=0.01", "--out", "x.csv/"], "x.csv/: names no file");
    // --baud means nothing without a serial line (it was taken silently).
    bad_input(&["simulate", "--baud", "9600", "--set", "sim.duration_s=0.01"], "--device");
    // A dangling symlink as the run folder: the link and its target named.
    let link = dir.path().join("dangling");
    std::os::unix::fs::symlink(dir.path().join("nowhere"), &link).unwrap();
    bad_input(
        &["run", "--inproc", "--set", "sim.duration_s=0.01", "--out-dir", link.to_str().unwrap()],
        "nowhere, which does not exist",
    );
}

#[test]
fn ctrl_c_in_a_campaign_names_no_simulated_time() {
    let dir = tempfile::tempdir().unwrap();
    let grid = "\n[set]\n\"sim.duration_s\" = 20\n\n[[cases]]\ngrid = { \"controller.velocity_gain_n_s_m\" = [1e7, 2e7, 3e7, 4e7, 5e7, 6e7, 7e7, 8e7] }\n";
    let f = campaign(dir.path(), "\"digest\"", grid);
    let camp = dir.path().join("camp");
    let child = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .args(["campaign", "run", f.to_str().unwrap(), "--out", camp.to_str().unwrap(), "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Signalled once the first case has its record: the worker is under way.
    let t = std::time::Instant::now();
    let recorded = || {
        std::fs::read_dir(camp.join("records"))
            .map_or(0, |r| r.flatten().filter(|e| !e.file_name().to_string_lossy().starts_with('.')).count())
    };
    while recorded() == 0 {
        assert!(t.elapsed() < std::time::Duration::from_secs(60), "no record");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: kill(2) on our child; no memory involved.
    unsafe { libc_kill(child.id() as i32, 2) };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("error: interrupted") && !err.contains("t = "), "{err}");
}

#[test]
fn a_tmpdir_that_cannot_hold_the_socket_is_named_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let deep = dir.path().join("d".repeat(100));
    std::fs::create_dir(&deep).unwrap();
    let missing = dir.path().join("gone");
    for (tmpdir, needle) in [(&missing, "not a folder"), (&deep, "too long for a socket path")] {
        let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
            .args(["simulate", "--link", "uds", "--set", "sim.duration_s=0.01"])
            .env("TMPDIR", tmpdir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("TMPDIR=") && err.contains(needle) && err.trim_end().lines().count() == 1, "{err}");
    }
    // Read-only (root writes anywhere else): a read-only mount of its own.
    if Command::new("unshare").args(["-m", "true"]).status().is_ok_and(|s| s.success()) {
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        let script = format!(
            "mount -t tmpfs -o size=64k,ro tmpfs {r} && TMPDIR={r} {exe} simulate --link uds --set sim.duration_s=0.01",
            r = ro.display(),
            exe = env!("CARGO_BIN_EXE_mill-host")
        );
        let out = Command::new("unshare").args(["-m", "sh", "-c", &script]).stdout(Stdio::null()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("TMPDIR=") && err.contains("read-only") && !err.contains("os error"), "{err}");
    }
}

#[test]
fn the_users_environment_is_named_exit_2_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("qemu.sh");
    std::fs::write(&script, "#!/bin/sh\nexit 0\n").unwrap();
    let missing = dir.path().join("none");
    let qemu = |value: &std::ffi::OsStr, needle: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
            .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=0.01"])
            .env("MILL_QEMU", value)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        // One line: no board image built for a QEMU that cannot run.
        assert!(err.trim_end().lines().count() == 1 && err.contains("MILL_QEMU=") && err.contains(needle), "{err}");
    };
    qemu(dir.path().as_os_str(), "a folder, not a program");
    qemu(script.as_os_str(), "not an executable file");
    qemu(missing.as_os_str(), "no such file");
    qemu("".as_ref(), "empty");
    qemu("no-such-qemu".as_ref(), "not found on the path");
    let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=0.01"])
        .env("MILL_BOARD_IMAGE", dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("MILL_BOARD_IMAGE=") && err.contains("a folder, not a board image"), "{err}");
    // A current directory deleted under the shell: named, before the run.
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "mkdir d && cd d && rmdir ../d && exec '{}' simulate --out t.csv",
            env!("CARGO_BIN_EXE_mill-host")
        ))
        .current_dir(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("the current directory") && err.contains("/d is gone"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // One tick for a nanosecond: refused, naming the shortest run.
    bad_input(&["simulate", "--set", "sim.duration_s=1e-9"], "sim.duration_s >= 1.000e-4");
}

/// A fake `qemu-system-arm` running `body`, and a file that passes the
/// board image's ELF check: QEMU's failures without QEMU or an image.
fn fake_qemu(dir: &Path, body: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let qemu = dir.join("qemu-system-arm");
    std::fs::write(&qemu, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(&qemu, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let image = dir.join("mill-board");
    let mut elf = b"\x7fELF\x01\x01\x01".to_vec();
    elf.resize(18, 0);
    elf.extend_from_slice(&[40, 0]);
    std::fs::write(&image, elf).unwrap();
    (qemu, image)
}

#[test]
fn a_qemu_flooding_its_stderr_is_quoted_printable_and_clipped() {
    let dir = tempfile::tempdir().unwrap();
    let (qemu, image) =
        fake_qemu(dir.path(), "head -c 100000 /dev/zero >&2\nprintf '\\033[2J\\007 the end' >&2\nexit 1");
    let out = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .args(["simulate", "--link", "qemu", "--set", "sim.duration_s=0.01"])
        .env("MILL_QEMU", &qemu)
        .env("MILL_BOARD_IMAGE", &image)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(!out.stderr.iter().any(|&b| b < b' ' && b != b'\n'), "raw control bytes: {err:?}");
    assert!(err.len() < 800 && err.contains("exited: exit status: 1") && err.contains("the end"), "{err}");
}

#[test]
fn a_broken_qemu_costs_bench_its_qemu_figures_only() {
    let dir = tempfile::tempdir().unwrap();
    // A QEMU that answers --version and fails to run anything.
    let (qemu, image) = fake_qemu(dir.path(), "[ \"$1\" = --version ] && exit 0\necho 'broken build' >&2\nexit 1");
    let prefix = format!("milltest_badqemu_{}_", std::process::id());
    let mut bench = Command::new(env!("CARGO_BIN_EXE_mill-host"));
    bench.args(["bench", "--ipc-prefix", &prefix]).env("MILL_QEMU", &qemu).env("MILL_BOARD_IMAGE", &image);
    // The failure named, then the bench goes on to its next round (the
    // other figures): signalled there, it ends as an interrupted bench.
    let (code, _) = super::interrupted(bench, |child| {
        use std::io::BufRead;
        let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
        let mut seen = String::new();
        let mut named = false;
        for l in lines.by_ref() {
            let l = l.unwrap();
            if l.contains("skipped: QEMU failed in round 1") && l.contains("broken build") {
                named = true;
            }
            if l.contains("round 2/") {
                break;
            }
            seen.push_str(&(l + "\n"));
        }
        assert!(named, "the QEMU failure was not named before round 2: {seen}");
        std::thread::spawn(move || lines.for_each(drop));
    });
    super::remove_prefix(&prefix);
    assert_eq!(code, Some(130));
}

#[test]
fn ctrl_c_in_a_study_names_no_simulated_time() {
    let dir = tempfile::tempdir().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_mill-host"))
        .args(["study", "b7", "--points", "200", "--out", dir.path().to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Signalled once it has spent 0.3 s of CPU (its runs under way; a
    // study writes nothing before its end): utime, field 14 of /proc/PID/stat.
    let stat = format!("/proc/{}/stat", child.id());
    let ticks = || -> u64 {
        let s = std::fs::read_to_string(&stat).unwrap_or_default();
        s.rsplit_once(')').and_then(|(_, r)| r.split_whitespace().nth(11)?.parse().ok()).unwrap_or(0)
    };
    let t = std::time::Instant::now();
    while ticks() < 30 {
        assert!(t.elapsed() < std::time::Duration::from_secs(60), "the study never got under way");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // SAFETY: kill(2) on our child; no memory involved.
    unsafe { libc_kill(child.id() as i32, 2) };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("error: interrupted") && !err.contains("t = "), "{err}");
}
