//! Campaigns end to end through `mill-host campaign`: the merged table is
//! the same bytes whether the cases ran in one process, as shards given on
//! the command line, as a Kubernetes Indexed Job's indices, after a killed
//! worker was resumed, or as a job array on a real Slurm (started by
//! `.ci/slurm-cluster up` in CI) with one task cancelled and the campaign
//! submitted again.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use host::campaign::log::{self, Frame, Next, Reader};
use tests::{binary, signal};

/// The whole records of a campaign folder's logs, with their logs.
fn records(dir: &Path) -> Vec<(PathBuf, Frame)> {
    let mut out = Vec::new();
    for (path, _) in log::logs(&dir.join("records")) {
        let Ok(mut r) = Reader::open(&path) else { continue };
        while let Next::Frame(f) = r.next_frame() {
            out.push((path.clone(), f));
        }
    }
    out
}

/// A campaign of `cases` simulate cases (a 4 × 4 × cases/16 grid).
fn campaign_file(dir: &Path, name: &str, duration_s: f64, cases: usize) -> PathBuf {
    let third: Vec<String> = (0..cases / 16).map(|i| format!("{:.1}", -5.0 + 2.5 * i as f64)).collect();
    let text = format!(
        "[campaign]\nname = \"{name}\"\nrun = \"simulate\"\nfields = [\"y_amplitude_m\", \"peak_force_n\", \"controller.margins.gain_margin_db\", \"digest\"]\n\n\
         [set]\n\"sim.duration_s\" = {duration_s}\n\"controller.law\" = \"velocity\"\n\n\
         [[cases]]\ngrid = {{ \"controller.velocity_gain_n_s_m\" = [5e6, 1e7, 2e7, 4e7], \"actuator.delay_samples\" = [1, 2, 3, 4], \"disturbance.sigma2_rad_s\" = [{}] }}\n",
        third.join(", ")
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// A campaign of `n` one-tick simulate cases (law off): a grid of
/// 1000 velocity gains (the law is off: they only make the cases distinct)
/// × n/1000 detunings.
fn one_tick_campaign(dir: &Path, name: &str, n: usize) -> PathBuf {
    let (a, b) = (1000.min(n), n / 1000.min(n));
    let gains: Vec<String> = (0..a).map(|i| format!("{}.0", 1_000_000 + i)).collect();
    let sigmas: Vec<String> = (0..b).map(|i| format!("{:.3}", 0.001 * i as f64)).collect();
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(
        &file,
        format!(
            "[campaign]\nname = \"{name}\"\nrun = \"simulate\"\nfields = [\"y_amplitude_m\", \"digest\"]\n\
             [set]\n\"sim.duration_s\" = 0.0001\n\"controller.law\" = \"off\"\n\
             [[cases]]\ngrid = {{ \"controller.velocity_gain_n_s_m\" = [{}], \"disturbance.sigma2_rad_s\" = [{}] }}\n",
            gains.join(", "),
            sigmas.join(", ")
        ),
    )
    .unwrap();
    file
}

fn mill(args: &[&str]) -> Output {
    Command::new(binary("mill-host")).args(args).output().unwrap()
}

fn mill_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(binary("mill-host"));
    cmd.args(args).env_remove("SLURM_ARRAY_TASK_ID").env_remove("SLURM_ARRAY_TASK_COUNT");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

fn ok(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "exit {:?}: {err}", out.status.code());
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The table of an unsharded local run.
fn local_table(file: &Path, dir: &Path) -> String {
    ok(&mill(&["campaign", "run", s(file), "--out", s(dir), "--threads", "2"]));
    ok(&mill(&["campaign", "merge", s(dir)]));
    std::fs::read_to_string(dir.join("results.csv")).unwrap()
}

#[test]
fn shards_and_indexed_jobs_merge_to_the_local_table_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let file = campaign_file(tmp.path(), "shards", 0.05, 64);
    let plan = ok(&mill(&["campaign", "plan", s(&file)]));
    assert!(plan.contains("64 simulate cases"), "{plan}");
    let local = local_table(&file, &tmp.path().join("local"));
    assert_eq!(local.lines().count(), 65);
    assert!(local.lines().skip(1).all(|l| l.ends_with(",ok")), "{local}");
    // Eight shards from the command line, in any order.
    let sharded = tmp.path().join("sharded");
    for i in [5, 0, 7, 2, 1, 6, 3, 4] {
        ok(&mill(&["campaign", "run", s(&file), "--out", s(&sharded), "--shard", &format!("{i}/8"), "--threads", "1"]));
    }
    ok(&mill(&["campaign", "merge", s(&sharded)]));
    assert_eq!(std::fs::read_to_string(sharded.join("results.csv")).unwrap(), local);
    // A Kubernetes Indexed Job: JOB_COMPLETION_INDEX and the completions.
    let k8s = tmp.path().join("k8s");
    for i in 0..3 {
        let index = i.to_string();
        ok(&mill_env(
            &["campaign", "run", s(&file), "--out", s(&k8s)],
            &[("JOB_COMPLETION_INDEX", &index), ("MILL_SHARD_COUNT", "3")],
        ));
    }
    ok(&mill(&["campaign", "merge", s(&k8s)]));
    assert_eq!(std::fs::read_to_string(k8s.join("results.csv")).unwrap(), local);
    // A missing shard shows as missing, and the merge says so (exit 1).
    let partial = tmp.path().join("partial");
    ok(&mill(&["campaign", "run", s(&file), "--out", s(&partial), "--shard", "0/2"]));
    let out = mill(&["campaign", "merge", s(&partial)]);
    assert_eq!(out.status.code(), Some(1));
    let table = std::fs::read_to_string(partial.join("results.csv")).unwrap();
    let missing = table.lines().filter(|l| l.ends_with(",missing")).count();
    assert!(missing > 10 && missing < 54, "{missing} missing");
}

#[test]
fn a_killed_worker_resumes_where_it_stopped() {
    let tmp = tempfile::tempdir().unwrap();
    let file = campaign_file(tmp.path(), "resume", 10.0, 32);
    let local = local_table(&file, &tmp.path().join("local"));
    let dir = tmp.path().join("killed");
    let mut child = Command::new(binary("mill-host"))
        .args(["campaign", "run", s(&file), "--out", s(&dir), "--threads", "1"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let records = |d: &Path| records(d).len();
    while records(&dir) < 5 && started.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    signal(child.id(), libc::SIGKILL);
    let _ = child.wait();
    let done = records(&dir);
    assert!((5..32).contains(&done), "killed mid-way: {done} records");
    let again = ok(&mill(&["campaign", "run", s(&file), "--out", s(&dir), "--threads", "2"]));
    assert!(again.contains(&format!("{done} done before")), "{again}");
    ok(&mill(&["campaign", "merge", s(&dir)]));
    assert_eq!(std::fs::read_to_string(dir.join("results.csv")).unwrap(), local);
}

#[test]
fn bad_campaigns_are_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let head = "[campaign]\nname = \"bad\"\nrun = \"simulate\"\nfields = [\"digest\"]\n";
    let cases = [
        (
            "unknown-key.toml",
            format!("{head}[[cases]]\ngrid = {{ \"mill.mas_kg\" = [1e5] }}\n"),
            "did you mean `mill.mass_kg`",
        ),
        (
            "out-of-range.toml",
            format!("{head}[[cases]]\nlist = [{{ \"lubrication.contact_ratio\" = 1.5 }}]\n"),
            "case 1",
        ),
        ("empty-grid.toml", format!("{head}[[cases]]\ngrid = {{ \"mill.mass_kg\" = [] }}\n"), "no values"),
        ("no-cases.toml", head.to_string(), "no [[cases]]"),
        ("unknown-field.toml", format!("{head}typo = 1\n[[cases]]\nlist = [{{}}]\n"), "unknown field `typo`"),
        (
            "huge.toml",
            format!(
                "{head}[[cases]]\ngrid = {{ \"mill.mass_kg\" = [{}], \"mill.k2_n_m\" = [{}] }}\n",
                (0..1001).map(|i| format!("{}.0", 100_000 + i)).collect::<Vec<_>>().join(","),
                (0..1001).map(|i| format!("{}.0", 1.8e11 as u64 + i)).collect::<Vec<_>>().join(",")
            ),
            "--force",
        ),
        (
            "zip.toml",
            format!("{head}[[cases]]\nzip = {{ \"mill.mass_kg\" = [1e5, 2e5], \"mill.k2_n_m\" = [1e11] }}\n"),
            "differ in length",
        ),
        (
            "fields-against-each-other.toml",
            format!("{head}[[cases]]\nlist = [{{}}, {{ \"mill.exit_thickness_m\" = 0.2 }}]\n"),
            "case 2 (cases block 1): scenario: mill.exit_thickness_m = 0.2",
        ),
        (
            "huge-over-blocks.toml",
            format!(
                "{head}{}",
                (0..3)
                    .map(|b| format!(
                        "[[cases]]\ngrid = {{ \"mill.mass_kg\" = [{}], \"mill.k2_n_m\" = [{}] }}\n",
                        (0..600).map(|i| format!("{}.0", 100_000 + 1000 * b + i)).collect::<Vec<_>>().join(","),
                        (0..600).map(|i| format!("{}.0", 1.8e11 as u64 + i)).collect::<Vec<_>>().join(",")
                    ))
                    .collect::<String>()
            ),
            "1080000 cases is more than 1000000",
        ),
        (
            "bad-field.toml",
            head.replace("[\"digest\"]", "[\"no_such_field\"]") + "[[cases]]\nlist = [{}]\n",
            "no \"no_such_field\"",
        ),
    ];
    for (name, text, says) in &cases {
        let file = write(name, text);
        let out = mill(&["campaign", "plan", s(&file)]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(says) && err.trim().lines().count() == 1, "{name}: {err}");
        assert!(!tmp.path().join("out").exists());
    }
    // A shard out of range, a folder of another campaign, a folder of other files.
    let good = campaign_file(tmp.path(), "good", 0.01, 16);
    let other = campaign_file(tmp.path(), "other", 0.02, 16);
    let dir = tmp.path().join("dir");
    for (args, says) in [
        (vec!["campaign", "run", s(&good), "--out", s(&dir), "--shard", "8/8"], "--shard \"8/8\""),
        (vec!["campaign", "run", s(&good), "--out", s(&dir), "--threads", "100000"], "--threads 100000"),
    ] {
        let out = mill(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(says), "{args:?}");
    }
    ok(&mill(&["campaign", "run", s(&good), "--out", s(&dir)]));
    let out = mill(&["campaign", "run", s(&other), "--out", s(&dir)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("holds the records of campaign \"good\""), "{err}");
    let stranger = tmp.path().join("stranger");
    std::fs::create_dir(&stranger).unwrap();
    std::fs::write(stranger.join("notes.txt"), "mine").unwrap();
    let out = mill(&["campaign", "run", s(&good), "--out", s(&stranger)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("notes.txt"));
    // A refused folder is left as it was.
    let names: Vec<_> = std::fs::read_dir(&stranger).unwrap().flatten().map(|e| e.file_name()).collect();
    assert_eq!(names, ["notes.txt"]);
}

/// The plan's ids as `campaign plan --cases` prints them, run from `cwd`.
fn ids(cwd: &Path, file: &str) -> String {
    let out = Command::new(binary("mill-host"))
        .current_dir(cwd)
        .args(["campaign", "plan", file, "--cases"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| l.split_whitespace().next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn a_case_has_the_same_id_by_any_path_from_any_folder() {
    // A regress campaign names files (its golden folder, its scenarios):
    // its ids must not depend on how the campaign file is reached, or a
    // Slurm task (given the absolute path) finds another campaign's records.
    let tmp = tempfile::tempdir().unwrap();
    let reg = tmp.path().join("reg");
    std::fs::create_dir(&reg).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    for d in ["scenarios", "golden"] {
        std::fs::create_dir(reg.join(d)).unwrap();
        for e in std::fs::read_dir(root.join(d)).unwrap().flatten() {
            std::fs::copy(e.path(), reg.join(d).join(e.file_name())).unwrap();
        }
    }
    std::fs::write(
        reg.join("reg.toml"),
        "[campaign]\nname = \"reg\"\nrun = \"regress\"\ngolden = \"golden\"\nfields = [\"verdict\"]\n[[cases]]\nscenarios = \"scenarios\"\n",
    )
    .unwrap();
    let from_above = ids(tmp.path(), "reg/reg.toml");
    assert!(!from_above.is_empty());
    assert_eq!(ids(&reg, "reg.toml"), from_above);
    assert_eq!(ids(Path::new("/"), s(&reg.join("reg.toml"))), from_above);
}

fn have_slurm() -> bool {
    Command::new("sinfo").args(["-h", "-o", "%T"]).output().is_ok_and(|o| o.status.success() && !o.stdout.is_empty())
}

fn active(job: &str) -> usize {
    let out = Command::new("squeue").args(["-h", "-j", job]).output().unwrap();
    String::from_utf8_lossy(&out.stdout).lines().count()
}

/// The case ids of a campaign folder's plan, in plan order.
fn plan_ids(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("plan.json")).unwrap();
    text.lines().skip(1).map(|l| serde_json::from_str::<Vec<String>>(l).unwrap().remove(0)).collect()
}

/// The case indices of the whole records in the logs of `shard`.
fn shard_records(dir: &Path, shard: host::campaign::Shard) -> Vec<u64> {
    let mut out = Vec::new();
    for (path, _) in log::logs(&dir.join("records")).into_iter().filter(|(_, of)| *of == shard) {
        let Ok(mut r) = Reader::open(&path) else { continue };
        while let Next::Frame(f) = r.next_frame() {
            out.push(f.index);
        }
    }
    out
}

/// 10⁵ one-tick cases as a job array of 100 tasks, at most 8 at once, on
/// the one-node Slurm of `.ci/slurm-cluster`: one task cancelled while it
/// runs (some of its records written, not all), the campaign submitted
/// again (only that task runs), the merge the same bytes as the campaign
/// run in one local process on two threads (run beside the job array).
#[test]
#[ignore = "35 s on two loaded cores, with a Slurm: run with --include-ignored (CI does)"]
fn a_slurm_job_array_with_a_cancelled_task_resubmitted_merges_to_the_local_table() {
    if !have_slurm() {
        assert!(
            std::env::var_os("MILL_REQUIRE_SLURM").is_none(),
            "a running Slurm is required here (.ci/slurm-cluster up)"
        );
        eprintln!("skipped: no Slurm cluster answers sinfo (CI starts one with .ci/slurm-cluster up)");
        return;
    }
    let (n, tasks, at_once) = (100_000usize, 100u64, 8usize);
    // The folder must be where the Slurm tasks can write (here: this machine).
    let tmp = tempfile::tempdir().unwrap();
    let file = one_tick_campaign(tmp.path(), "slurm", n);
    let dir = tmp.path().join("slurm");
    let submit = |wait: bool| {
        let mut args = vec!["campaign", "submit", s(&file), "--out", s(&dir), "--slurm"];
        args.extend(["--array-tasks", "100", "--max-parallel", "8"]);
        if !wait {
            args.push("--no-wait");
        }
        mill(&args)
    };
    let started = Instant::now();
    let first = submit(false);
    ok(&first);
    let job = String::from_utf8_lossy(&first.stdout).trim().to_string();
    assert!(job.chars().all(|c| c.is_ascii_digit()) && !job.is_empty(), "job id {job:?}");
    assert!(dir.join("campaign.sbatch").is_file(), "the script is kept for the user");
    let submitted = started.elapsed().as_secs_f64();
    // The local table meanwhile, in one process.
    let whole = tmp.path().join("local");
    let local_run = Command::new(binary("mill-host"))
        .args(["campaign", "run", s(&file), "--out", s(&whole), "--threads", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let ids = plan_ids(&dir);
    assert_eq!(ids.len(), n);
    let shard = |t: u64| host::campaign::Shard::parse(&format!("{t}/{tasks}")).unwrap();
    let owned = |t: u64| ids.iter().filter(|id| shard(t).owns(id)).count();
    // Cancel one task mid-way: a running one that has written some of its
    // records and not all. A cancel that reaches a task only once it has
    // ended leaves it whole: then another is caught.
    let (mut cancelled, mut most_running) = (None, 0);
    while cancelled.is_none() && active(&job) > 0 && started.elapsed() < Duration::from_secs(300) {
        let running = Command::new("squeue").args(["-h", "-j", &job, "-t", "RUNNING", "-o", "%K"]).output().unwrap();
        let running: Vec<u64> =
            String::from_utf8_lossy(&running.stdout).lines().filter_map(|l| l.trim().parse().ok()).collect();
        most_running = most_running.max(running.len());
        for t in running {
            let done = shard_records(&dir, shard(t)).len();
            if done >= 1 && done < owned(t) {
                let task = format!("{job}_{t}");
                assert!(Command::new("scancel").arg(&task).status().unwrap().success());
                while active(&task) > 0 && started.elapsed() < Duration::from_secs(300) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                if shard_records(&dir, shard(t)).len() < owned(t) {
                    cancelled = Some(t);
                }
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let cancelled = cancelled.expect("no task was caught running mid-way");
    while active(&job) > 0 && started.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let first_job = started.elapsed().as_secs_f64();
    assert!(most_running <= at_once, "{most_running} tasks ran at once: --max-parallel 8");
    let recorded: std::collections::HashSet<u64> = shard_records(&dir, shard(cancelled)).into_iter().collect();
    let missing: Vec<&String> = ids
        .iter()
        .enumerate()
        .filter(|(i, id)| shard(cancelled).owns(id) && !recorded.contains(&(*i as u64)))
        .map(|(_, id)| id)
        .collect();
    let partial = mill(&["campaign", "merge", s(&dir)]);
    assert_eq!(partial.status.code(), Some(1), "task {cancelled}'s cases are missing");
    let said: serde_json::Value = serde_json::from_slice(&partial.stdout).unwrap();
    let mut named: Vec<&str> = said["missing"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
    named.sort_unstable();
    let mut want: Vec<&str> = missing.iter().map(|id| id.as_str()).collect();
    want.sort_unstable();
    assert_eq!(named, want, "the merge names the cancelled task's missing cases");
    // Again: only what is missing runs (one task: the cancelled one), then the merge.
    let resubmitted = started.elapsed().as_secs_f64();
    let again = submit(true);
    let err = ok(&again);
    assert!(err.contains(&format!("{n} of {n} cases done")), "{err}");
    let resubmission = started.elapsed().as_secs_f64() - resubmitted;
    let second = std::fs::read_to_string(dir.join("logs").join("last-job")).unwrap().trim().to_string();
    let names = |sub: &str| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let logs: Vec<String> = names("logs").into_iter().filter(|n| n.starts_with(&format!("slurm-{second}_"))).collect();
    assert_eq!(logs, [format!("slurm-{second}_{cancelled}.out")], "the resubmission ran only the cancelled task");
    // A log a shard, the cancelled one's second attempt, the claims.
    assert_eq!(names("records").len(), tasks as usize + 2, "{:?}", names("records"));
    let out = local_run.wait_with_output().unwrap();
    ok(&out);
    ok(&mill(&["campaign", "merge", s(&whole)]));
    let table = std::fs::read(dir.join("results.csv")).unwrap();
    assert!(table == std::fs::read(whole.join("results.csv")).unwrap(), "the Slurm table differs from the local one");
    let script = std::fs::read_to_string(dir.join("campaign.sbatch")).unwrap();
    assert!(script.contains("--shard \"${SLURM_ARRAY_TASK_ID}/100\""), "{script}");
    eprintln!(
        "{n} cases in {tasks} tasks: submitted (planned) in {submitted:.1} s, the job array ended at {first_job:.1} s \
         (task {cancelled} cancelled with {} of {} records; at most {most_running} tasks at once), \
         resubmitted, run and merged in {resubmission:.1} s, the local table done at {:.1} s; \
         {} files in records/, {} in logs/",
        recorded.len(),
        owned(cancelled),
        started.elapsed().as_secs_f64(),
        names("records").len(),
        names("logs").len()
    );
}

/// The `N` of `N <word>` in a worker's summary line.
fn count(line: &str, word: &str) -> usize {
    let at = line.find(word).unwrap_or_else(|| panic!("no {word:?} in {line}"));
    line[..at].trim_end().rsplit(' ').next().unwrap().parse().unwrap()
}

#[test]
fn run_and_merge_judge_a_record_alike_and_every_refusal_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let file = campaign_file(tmp.path(), "judged", 0.01, 16);
    let dir = tmp.path().join("c");
    ok(&mill(&["campaign", "run", s(&file), "--out", s(&dir)]));
    let mut frames = records(&dir);
    let log = frames[0].0.clone();
    assert!(frames.iter().all(|(p, _)| *p == log), "one worker, one log");
    // One record of another campaign, one `ok` with no fields: the log
    // written again with those two records changed (framed anew).
    let edit = |f: &mut Frame, change: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_slice(&f.payload).unwrap();
        change(&mut v);
        f.payload = v.to_string().into_bytes();
    };
    edit(&mut frames[0].1, &|v| v["campaign"] = "0123456789abcdef".into());
    edit(&mut frames[1].1, &|v| v["fields"] = serde_json::json!([]));
    let mut bytes = log::header(Reader::open(&log).unwrap().lanes);
    for (_, f) in &frames {
        bytes.extend(log::frame(f.index, f.lane, &f.payload));
    }
    std::fs::write(&log, bytes).unwrap();
    let records = [log.clone(), log];
    let merged = mill(&["campaign", "merge", s(&dir)]);
    assert_eq!(merged.status.code(), Some(1));
    let err = String::from_utf8_lossy(&merged.stderr);
    assert!(err.contains("2 cases have no record merge can take") && err.contains("2 refused"), "{err}");
    let named = |p: &Path, why: &str| err.contains(&format!("{}: {why}", p.display()));
    assert!(
        named(&records[0], "a record of campaign id 0123456789abcdef") || named(&records[1], "ok with 0 fields"),
        "{err}"
    );
    // What merge will not take, run runs again; then the campaign is whole.
    let again = ok(&mill(&["campaign", "run", s(&file), "--out", s(&dir)]));
    assert!(again.contains("14 done before, 2 ok"), "{again}");
    ok(&mill(&["campaign", "merge", s(&dir)]));
}

#[test]
fn two_workers_on_one_folder_run_each_case_once() {
    let tmp = tempfile::tempdir().unwrap();
    let file = campaign_file(tmp.path(), "shared", 2.0, 32);
    let dir = tmp.path().join("c");
    let worker = || {
        Command::new(binary("mill-host"))
            .args(["campaign", "run", s(&file), "--out", s(&dir), "--threads", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (worker(), worker());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let (a, b) = (ok(&a), ok(&b));
    let ran = count(&a, "ok,") + count(&a, "failed now") + count(&b, "ok,") + count(&b, "failed now");
    assert_eq!(ran, 32, "each case run once:\n{a}\n{b}");
    assert!(count(&a, "run by another") + count(&b, "run by another") > 0, "they overlapped:\n{a}\n{b}");
    ok(&mill(&["campaign", "merge", s(&dir)]));
}

/// The fixtures of `tests/tests/data`: a campaign, a folder of it in the
/// layout before shard logs (one record file per case) and its table, as
/// that layout's code wrote them.
fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        if e.path().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

#[test]
fn the_table_is_the_same_bytes_as_the_one_file_per_case_layout_wrote() {
    let tmp = tempfile::tempdir().unwrap();
    let want = std::fs::read_to_string(data("campaign-v1.csv")).unwrap();
    // Today's layout: run, sharded and resumed the same, but for the case
    // ids, which hash the project's version and every field of the case's
    // scenario: a key added since the fixture changes each of them.
    let file = data("campaign-v1.toml");
    let without_ids =
        |t: &str| -> Vec<String> { t.lines().map(|l| l.split_once(',').unwrap().1.to_string()).collect() };
    assert_eq!(without_ids(&local_table(&file, &tmp.path().join("new"))), without_ids(&want));
    // A folder of the layout before shard logs still merges, byte for byte.
    let old = tmp.path().join("old");
    copy_dir(&data("campaign-v1"), &old);
    ok(&mill(&["campaign", "merge", s(&old)]));
    assert_eq!(std::fs::read_to_string(old.join("results.csv")).unwrap(), want);
    // Running into it is refused in one line that says what to do.
    let out = mill(&["campaign", "run", s(&file), "--out", s(&old)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("layout before shard logs") && err.contains("into a new folder"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn a_torn_last_record_is_named_by_merge_and_its_case_run_again() {
    let tmp = tempfile::tempdir().unwrap();
    let file = campaign_file(tmp.path(), "torn", 0.01, 16);
    let local = local_table(&file, &tmp.path().join("local"));
    let dir = tmp.path().join("c");
    ok(&mill(&["campaign", "run", s(&file), "--out", s(&dir), "--threads", "1"]));
    // A worker killed while writing its last record: the frame cut short.
    let frames = records(&dir);
    let (log, last) = frames.last().unwrap().clone();
    let len = std::fs::metadata(&log).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&log).unwrap();
    f.set_len(len - 5).unwrap();
    drop(f);
    let merged = mill(&["campaign", "merge", s(&dir)]);
    assert_eq!(merged.status.code(), Some(1));
    let said: serde_json::Value = serde_json::from_slice(&merged.stdout).unwrap();
    assert_eq!(said["missing"].as_array().unwrap().len(), 1, "{said}");
    let refused = said["refused"].to_string();
    assert!(refused.contains(&format!("a torn record (cut short) at byte {}", last.offset)), "{refused}");
    let again = ok(&mill(&["campaign", "run", s(&file), "--out", s(&dir), "--threads", "1"]));
    assert!(again.contains("15 done before, 1 ok"), "{again}");
    let worker = std::fs::read_to_string(dir.join("logs/worker-0-of-1.log")).unwrap();
    assert!(worker.contains(&format!("cut a torn record (cut short) at byte {}", last.offset)), "{worker}");
    let merged = ok(&mill(&["campaign", "merge", s(&dir)]));
    assert!(merged.contains("16 of 16 cases done"), "{merged}");
    assert_eq!(std::fs::read_to_string(dir.join("results.csv")).unwrap(), local);
    // A shard run again once it is done writes no new file.
    let files = std::fs::read_dir(dir.join("records")).unwrap().count();
    let again = ok(&mill(&["campaign", "run", s(&file), "--out", s(&dir), "--threads", "1"]));
    assert!(again.contains("16 done before, 0 ok"), "{again}");
    assert_eq!(std::fs::read_dir(dir.join("records")).unwrap().count(), files);
}

/// A child's exit, stderr, wall seconds, CPU seconds (user and system)
/// and peak resident memory (KiB).
///
/// The peak is the child's own: its VmHWM in /proc, read every 5 ms until
/// it exits (a flat memory is what is asserted, so the last 5 ms cannot
/// hide a growth). Not wait4's ru_maxrss: exec carries the spawning
/// process's high-water mark into it, and this test process, its sibling
/// tests in threads, holds tables of 10⁵ rows.
// The child is reaped by wait4 (for its rusage), not by `Child::wait`.
#[allow(clippy::zombie_processes)]
fn measured(args: &[&str]) -> (i32, String, f64, f64, i64) {
    let started = Instant::now();
    let mut child =
        Command::new(binary("mill-host")).args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut err = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut err).unwrap();
        err
    });
    let status_file = format!("/proc/{}/status", child.id());
    let mut peak_kib = 0i64;
    // A zombie has no memory left to report (no VmHWM): the child has exited.
    while let Some(v) = std::fs::read_to_string(&status_file)
        .ok()
        .and_then(|t| t.lines().find_map(|l| l.strip_prefix("VmHWM:")).map(str::to_owned))
    {
        peak_kib = peak_kib.max(v.trim().trim_end_matches("kB").trim().parse().unwrap_or(0));
        std::thread::sleep(Duration::from_millis(5));
    }
    let (mut status, mut usage) = (0, unsafe { std::mem::zeroed::<libc::rusage>() });
    // SAFETY: wait4 on our own child, with valid pointers.
    assert_eq!(unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) }, child.id() as i32);
    let err = reader.join().unwrap();
    let cpu = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let cpu_s = cpu(usage.ru_utime) + cpu(usage.ru_stime);
    (libc::WEXITSTATUS(status), err, started.elapsed().as_secs_f64(), cpu_s, peak_kib)
}

/// One-tick cases at scale (10⁵ here; `MILL_CAMPAIGN_SCALE_CASES` for more,
/// as docs/performance.md measured 10⁶): planned, run as four shards two
/// at a time, one killed mid-way and resumed, merged; the table equals an
/// unsharded run's, each shard wrote at most two files, and the memory of
/// every step is flat (bounded whatever the count).
#[test]
#[ignore = "about a minute on two cores: run with --include-ignored (CI does)"]
fn a_hundred_thousand_one_tick_cases_sharded_killed_and_resumed_merge_alike() {
    let n: usize = std::env::var("MILL_CAMPAIGN_SCALE_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(100_000);
    let tmp = tempfile::tempdir().unwrap();
    let file = one_tick_campaign(tmp.path(), "scale", n);
    let dir = tmp.path().join("c");
    let mut report = Vec::new();
    let mut step = |name: &str, args: &[&str]| {
        let (code, err, secs, cpu_s, kib) = measured(args);
        assert_eq!(code, 0, "{name}: {err}");
        report.push(format!("{name}: {secs:.1} s, {cpu_s:.1} s CPU, peak {} MiB", kib / 1024));
        assert!(kib < 32 * 1024, "{name}: peak {kib} KiB: memory grows with the cases");
        err
    };
    let plan = step("plan", &["campaign", "plan", s(&file)]);
    assert!(plan.contains(&format!("{n} simulate cases")), "{plan}");
    // Shards 0 and 1 at once; shard 0 killed once its log holds a tenth of its cases.
    let shard = |i: u32| {
        Command::new(binary("mill-host"))
            .args(["campaign", "run", s(&file), "--out", s(&dir), "--shard", &format!("{i}/4"), "--threads", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    std::fs::create_dir_all(&dir).unwrap();
    let first = step(
        "run shard 3 (plans the folder)",
        &["campaign", "run", s(&file), "--out", s(&dir), "--shard", "3/4", "--threads", "2"],
    );
    assert!(first.contains("0 failed now"), "{first}");
    let (mut zero, mut one) = (shard(0), shard(1));
    let started = Instant::now();
    // Counted, not collected: the test's own memory stays small (a child
    // forked from a large parent would count its pages in its peak).
    let shard_records = |d: &Path| {
        let mut n = 0;
        for (path, shard) in log::logs(&d.join("records")) {
            let Ok(mut r) = Reader::open(&path) else { continue };
            while shard.index == 0 && matches!(r.next_frame(), Next::Frame(_)) {
                n += 1;
            }
        }
        n
    };
    while shard_records(&dir) < n / 40 && started.elapsed() < Duration::from_secs(600) {
        std::thread::sleep(Duration::from_millis(50));
    }
    signal(zero.id(), libc::SIGKILL);
    let _ = zero.wait();
    let done = shard_records(&dir);
    assert!(done >= n / 40 && done < n / 4 - 1000, "killed mid-way: {done} records");
    assert!(one.wait().unwrap().success());
    let resumed =
        step("resume shard 0", &["campaign", "run", s(&file), "--out", s(&dir), "--shard", "0/4", "--threads", "2"]);
    assert!(resumed.contains(&format!("{done} done before")), "{resumed}");
    step("run shard 2", &["campaign", "run", s(&file), "--out", s(&dir), "--shard", "2/4", "--threads", "2"]);
    let merged = step("merge", &["campaign", "merge", s(&dir)]);
    assert!(merged.contains(&format!("{n} of {n} cases done")), "{merged}");
    let names: Vec<String> = std::fs::read_dir(dir.join("records"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    // Four shards, one of them run twice (the kill), and the claims.
    assert_eq!(names.len(), 6, "{names:?}");
    let logs = std::fs::read_dir(dir.join("logs")).unwrap().count();
    assert_eq!(logs, 4, "one worker log per shard");
    // The same campaign in one process, two threads: the same bytes.
    let whole = tmp.path().join("whole");
    step("run unsharded", &["campaign", "run", s(&file), "--out", s(&whole), "--threads", "2"]);
    step("merge unsharded", &["campaign", "merge", s(&whole)]);
    let sharded = std::fs::read(dir.join("results.csv")).unwrap();
    assert!(sharded == std::fs::read(whole.join("results.csv")).unwrap(), "the sharded table differs");
    eprintln!("{n} cases: {}", report.join("; "));
}

/// `campaign run --traces mcap` keeps each simulate case's trace, named by
/// its id, and each reads back to the digest its record holds (the same
/// run wrote both); the table is the one without traces; a campaign of
/// another run is refused before any work.
#[test]
fn kept_traces_are_the_recorded_runs_one_file_a_case() {
    let tmp = tempfile::tempdir().unwrap();
    let file = campaign_file(tmp.path(), "traced", 0.02, 16);
    let local = local_table(&file, &tmp.path().join("plain"));
    let dir = tmp.path().join("traced");
    ok(&mill(&["campaign", "run", s(&file), "--out", s(&dir), "--threads", "2", "--traces", "mcap"]));
    ok(&mill(&["campaign", "merge", s(&dir)]));
    let table = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert_eq!(table, local, "traces change nothing in the table");
    let header: Vec<&str> = table.lines().next().unwrap().split(',').collect();
    let digest_at = header.iter().position(|c| *c == "digest").unwrap();
    let rows: Vec<Vec<&str>> = table.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 16);
    assert_eq!(std::fs::read_dir(dir.join("traces")).unwrap().count(), 16, "one file a case");
    for row in &rows {
        let path = dir.join("traces").join(format!("{}.mcap", row[0]));
        let text = host::sim::recording::csv_text(&path).unwrap();
        let mut lines = text.lines();
        let columns: Vec<&str> = lines.next().unwrap().split(',').collect();
        let mut digest = host::output::TraceDigest::new(&columns);
        for line in lines {
            let values: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            digest.row(&values);
        }
        assert_eq!(digest.finish(), row[digest_at], "{}", path.display());
    }
    let afc = tmp.path().join("afc.toml");
    std::fs::write(
        &afc,
        "[campaign]\nname = \"afc\"\nrun = \"afc\"\naxis = \"vertical\"\nsigma = \"-1:1:3\"\nfields = [\"peak\"]\n\n[[cases]]\nlist = [{ \"controller.law\" = \"off\" }]\n",
    )
    .unwrap();
    let out = mill(&["campaign", "run", s(&afc), "--out", s(&tmp.path().join("afc")), "--traces", "csv"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--traces") && err.contains("run = simulate"), "{err}");
    assert!(!tmp.path().join("afc").exists(), "nothing made");
}
