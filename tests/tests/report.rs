//! What a person looks at: every plot is valid SVG with its series, the
//! report's `index.html` ties them together and opens in headless Chromium
//! without a console error, and the b7 study shows the paper's jump.

use std::path::Path;
use std::process::Command;

use host::study;
use tests::{binary, scenario};

/// Parses an SVG file and returns its text content (titles, axes, legend).
fn svg_text(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: not valid XML: {e}", path.display()));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg", "{}", path.display());
    root.descendants().filter(|n| n.is_text()).filter_map(|n| n.text()).map(str::trim).collect::<Vec<_>>().join("\n")
}

#[test]
fn the_b7_study_jumps_for_both_signs_and_not_for_1_87e14_with_hysteresis() {
    let dir = tempfile::tempdir().unwrap();
    let st = study::find("b7").unwrap();
    let r = study::run(st, &scenario(&[]), 21).unwrap();
    let [csv, svg] = r.write(dir.path()).unwrap();
    let jumps: Vec<bool> = r.series.iter().map(|s| s.jump.is_some()).collect();
    assert_eq!(jumps, [true, false, true]);
    for (s, jump) in r.series.iter().zip(jumps) {
        // Up and down sweeps part where Eq. 43 has three roots, and only there.
        assert_eq!(s.hysteresis > 0.1, jump, "{}: hysteresis {:.3}", s.label, s.hysteresis);
    }
    assert!(r.verdicts.iter().all(|v| v.supported && v.sweeps_agree), "{:?}", r.verdicts);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("series,sigma_rad_s,amplitude_m,stable,source,valid\n"));
    for source in [",analytic", ",sweep-up", ",sweep-down", ",false,analytic"] {
        assert!(text.contains(source), "{source} rows");
    }
    let labels = svg_text(&svg);
    for value in ["-1.87e16", "1.87e14", "1.87e16"] {
        for kind in ["Eq. 43 stable", "sweep up", "sweep down"] {
            let label = format!("force.b7 = {value}, {kind}");
            assert!(labels.contains(&label), "legend entry {label:?}");
        }
    }
    assert!(labels.contains("force.b7 = 1.87e16, Eq. 43 unstable"));
    assert!(labels.contains("slab kinematics valid below"), "the kinematic limit is marked");
    // Every row's validity is its amplitude against the series' limit.
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let s = r.series.iter().find(|s| format!("{:e}", s.value) == f[0]).unwrap();
        let (sigma, a): (f64, f64) = (f[1].parse().unwrap(), f[2].parse().unwrap());
        assert_eq!(f[5], s.validity.valid(sigma, a).to_string(), "{line}");
    }
    assert!(labels.contains("amplitude (mm)") && labels.contains("detuning σ2 (rad/s)"), "axes with units");
}

#[test]
fn a_bad_study_name_is_one_line_naming_the_choices() {
    let out = Command::new(binary("mill-host")).args(["study", "b8", "--out", "/tmp/never"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("contact-ratio, b2, b4, b7, c2, f2, f1, a1, a3"), "{err}");
}

/// The report of `mill-host run` (in-process, short): every plot and the page.
fn run_report(dir: &Path) {
    let out = Command::new(binary("mill-host"))
        .args(["run", "--inproc", "--report"])
        .arg(dir)
        .args(["--set", "sim.duration_s=0.4"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_run_report_has_every_plot_with_its_series_and_an_index() {
    let dir = tempfile::tempdir().unwrap();
    run_report(dir.path());
    let expect: &[(&str, &[&str])] = &[
        ("vertical.svg", &["control off", "control on", "y (mm)", "time t (s)"]),
        ("horizontal.svg", &["control off", "control on", "x (µm)"]),
        ("film.svg", &["control off", "z − z̄ (nm)"]),
        ("film-along.svg", &["control off", "control on", "film thickness z (µm)", "position in the bite ξ (mm)"]),
        ("vertical.svg", &["slab kinematics valid below"]),
        ("afc.svg", &["slab kinematics valid below"]),
        ("phase.svg", &["control off", "control on", "ẏ (mm/s)"]),
        ("poincare.svg", &["control off", "control on"]),
        ("force.svg", &["control on: applied u_y", "control on: command", "force (kN)"]),
        ("afc.svg", &["Eq. 43, stable", "control off: simulated", "control on: simulated"]),
        // The slab kinematics' limit on every plot with an axis for it.
        ("horizontal.svg", &["slab kinematics valid below"]),
        ("phase.svg", &["slab kinematics valid below |ẏ| = 0.334 m/s"]),
        ("poincare.svg", &["slab kinematics valid below |ẏ| = 0.334 m/s"]),
    ];
    let index = std::fs::read_to_string(dir.path().join("index.html")).unwrap();
    for (file, labels) in expect {
        let text = svg_text(&dir.path().join(file));
        for l in *labels {
            assert!(text.contains(l), "{file}: {l:?} missing");
        }
        assert!(index.contains(&format!("src=\"{file}\"")), "index.html shows {file}");
    }
    for f in ["summary.json", "trace-off.csv", "trace-on.csv", "afc.csv"] {
        assert!(index.contains(&format!("href=\"{f}\"")), "index.html links {f}");
    }
    // The plots with no axis for the limit name the rows beyond it, in their captions.
    let beyond = "Rows beyond the slab kinematics&#39; limit";
    let beyond_plain = "Rows beyond the slab kinematics' limit";
    let captions = index.matches(beyond).count() + index.matches(beyond_plain).count();
    // film, film-along and force; each in the alt text and the caption.
    assert_eq!(captions, 6, "{index}");
    // The summary: control off (0.5 mm at resonance) beyond the limit, on within it.
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(doc["valid"], false);
    assert_eq!(doc["off"]["valid"], false);
    assert_eq!(doc["on"]["valid"], true);
    let v = &doc["off"]["validity"];
    assert!(v["peak_velocity_m_s"].as_f64().unwrap() > v["limit_velocity_m_s"].as_f64().unwrap(), "{v}");
}

/// `simulate`'s summary on stdout, and its stderr.
fn simulate(sets: &[&str]) -> (serde_json::Value, String) {
    let mut cmd = Command::new(binary("mill-host"));
    cmd.args(["simulate", "--link", "inproc", "--set", "sim.duration_s=1"]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    (serde_json::from_slice(&out.stdout).unwrap(), err)
}

/// The paper's jump case (b7 = 1.87e16 at resonance; 0.37 mm after 1 s)
/// is beyond the slab kinematics: `valid` false and a warning; a small
/// forcing (P2 = 2e4 N, 18 µm steady, docs/model.md §3.5) is within them.
#[test]
fn the_summary_flags_a_run_beyond_the_slab_kinematics() {
    let (jump, err) = simulate(&["force.b7=1.87e16", "disturbance.sigma2_rad_s=0"]);
    assert_eq!(jump["valid"], false, "{jump}");
    let v = &jump["validity"];
    let (peak, limit) = (v["peak_velocity_m_s"].as_f64().unwrap(), v["limit_velocity_m_s"].as_f64().unwrap());
    assert!((0.33..0.34).contains(&limit) && peak > limit, "{v}");
    // Its steady amplitude is beyond v_lim/ω2 (0.296 mm) too, not only a transient.
    assert!(jump["y_amplitude_m"].as_f64().unwrap() > limit / 1128.9, "{jump}");
    assert!(err.contains("warning: beyond the slab kinematics' limit: amplitudes extrapolated"), "{err}");
    let (small, err) = simulate(&["force.b7=1.87e16", "disturbance.sigma2_rad_s=0", "disturbance.p2_n=2e4"]);
    assert_eq!(small["valid"], true, "{small}");
    assert!(small["validity"]["peak_velocity_m_s"].as_f64().unwrap() < limit);
    assert!(!err.contains("warning: beyond"), "{err}");
}

/// `study stability` over speed and λ with a law: the CSV's `valid` column
/// (no NaN), and a map panel per closure with the critical speed drawn.
#[test]
fn the_stability_study_has_a_valid_column_and_a_map_panel_per_closure() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(binary("mill-host"))
        .args(["study", "stability", "--out"])
        .arg(dir.path())
        .args(["--over", "mill.roll_speed_m_s=1:6:6", "--over", "lubrication.contact_ratio=0.4:0.6:2"])
        .args(["--set", "controller.law=velocity"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("beyond the slab kinematics' limit: amplitudes extrapolated"), "{stdout}");
    let csv = std::fs::read_to_string(dir.path().join("stability.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(header.last(), Some(&"valid"));
    assert!(!csv.contains("NaN") && !csv.contains("inf"), "{csv}");
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), header.len(), "{line}");
        assert!(["true", "false"].contains(&f[header.len() - 1]), "{line}");
    }
    assert!(csv.lines().any(|l| l.contains(",open,forced,") && l.ends_with(",false")), "{csv}");
    let map = svg_text(&dir.path().join("stability-map.svg"));
    for label in ["continuity closure", "paper closure", "paper: critical speed v_crit(λ)"] {
        assert!(map.contains(label), "{label:?} in {map}");
    }
}

#[test]
fn simulate_report_over_iceoryx2_has_the_latency_histogram() {
    let _g = tests::serial();
    let prefix = tests::Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(binary("mill-host"))
        .args(["simulate", "--link", "ipc", "--ipc-prefix", &prefix.0, "--report"])
        .arg(dir.path())
        .args(["--set", "sim.duration_s=0.2", "--set", "controller.law=velocity"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = svg_text(&dir.path().join("latency.svg"));
    assert!(text.contains("latency (µs)") && text.contains("ticks under 100 µs of 2000"), "{text}");
    for f in ["trace.csv", "summary.json", "index.html", "vertical.svg"] {
        assert!(dir.path().join(f).is_file(), "{f}");
    }
}

#[test]
fn the_report_opens_in_headless_chromium_without_console_errors() {
    let Some(chromium) = tests::chromium::find() else { return };
    let dir = tempfile::tempdir().unwrap();
    run_report(dir.path());
    let shot = dir.path().join("screenshot.png");
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new(chromium)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-quic"])
        .args(["--disable-background-networking", "--disable-component-update", "--disable-sync"])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(["--enable-logging=stderr", "--v=0", "--window-size=1100,4000"])
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", dir.path().join("index.html").display()))
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "chromium failed: {log}");
    let console: Vec<&str> =
        log.lines().filter(|l| l.contains("CONSOLE") || l.contains("ERR_FILE_NOT_FOUND")).collect();
    assert!(console.is_empty(), "console messages: {console:#?}");
    let png = std::fs::read(&shot).unwrap();
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 20_000,
        "a screenshot of a page with plots ({} bytes)",
        png.len()
    );
}

/// Columns `names` of a trace CSV, parsed.
fn trace_columns(path: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at: Vec<usize> = names.iter().map(|n| header.iter().position(|h| h == n).unwrap()).collect();
    let mut columns = vec![Vec::new(); names.len()];
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        for (c, &i) in columns.iter_mut().zip(&at) {
            c.push(fields[i].parse().unwrap());
        }
    }
    columns
}

/// What a person does with the report's time plots, in headless Chromium
/// over its DevTools protocol: every time plot is drawn; a drag across the
/// vertical plot zooms its time axis to the span dragged; the legend at a
/// time reads both traces' values at that row (the plotted numbers are
/// the trace's, bit for bit; the legend's to its six digits); a
/// double-click shows the whole run again; and nothing reaches the console.
#[test]
fn the_reports_time_plots_zoom_and_read_off_the_traces_values_in_headless_chromium() {
    let Some(chromium) = tests::chromium::find() else { return };
    let dir = tempfile::tempdir().unwrap();
    run_report(dir.path());
    let [t, y_off] =
        <[Vec<f64>; 2]>::try_from(trace_columns(&dir.path().join("trace-off.csv"), &["t_s", "y_m"])).unwrap();
    let [t_on, y_on] =
        <[Vec<f64>; 2]>::try_from(trace_columns(&dir.path().join("trace-on.csv"), &["t_s", "y_m"])).unwrap();
    assert_eq!(t, t_on, "the runs share their times");
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}", dir.path().join("index.html").display());
    let mut page = tests::chromium::Page::open(chromium, profile.path(), &url, (1100, 900));
    page.wait_for("document.body?.dataset.plots === 'ready'", std::time::Duration::from_secs(30));
    assert_eq!(page.eval("Object.keys(millPlots)"), serde_json::json!(["vertical", "horizontal", "film", "force"]));
    for id in ["vertical", "horizontal", "film", "force"] {
        let drawn = page.eval(&format!(
            "(() => {{ const c = document.querySelector('#plot-{id} canvas'); return c !== null && c.width > 0 && c.height > 0; }})()"
        ));
        assert_eq!(drawn, true, "{id}: a canvas");
    }
    // The vertical plot in view: its time axis and its plotting area in
    // the page's pixels. As text: the protocol's JSON may round a number
    // (Rust's parse of JavaScript's String(v) does not).
    let geometry = |page: &mut tests::chromium::Page| -> [f64; 6] {
        let v = page.eval(
            "(() => { const u = millPlots.vertical; u.over.scrollIntoView({block: 'center'}); \
             const r = u.over.getBoundingClientRect(); \
             return [u.scales.x.min, u.scales.x.max, r.left, r.top, r.width, r.height].map(String); })()",
        );
        let text: Vec<String> = serde_json::from_value(v).unwrap();
        <[f64; 6]>::try_from(text.iter().map(|s| s.parse().unwrap()).collect::<Vec<f64>>()).unwrap()
    };
    let [min, max, left, top, width, height] = geometry(&mut page);
    assert_eq!((min, max), (t[0], *t.last().unwrap()), "the whole run at first");
    assert_eq!(page.eval("millPlots.vertical.data[0].length"), t.len(), "every row of a short run");
    // Drag from row 1000 to row 1040 (4 ms of 0.4 s).
    let (k0, k1, k) = (1000, 1040, 1021);
    let pixel = |page: &mut tests::chromium::Page, time: f64| -> f64 {
        left + page.eval(&format!("millPlots.vertical.valToPos({time:?}, 'x')")).as_f64().unwrap()
    };
    let (x0, x1, y) = (pixel(&mut page, t[k0]), pixel(&mut page, t[k1]), top + height / 2.0);
    page.mouse("mousePressed", (x0, y), true);
    for i in 1..=4 {
        page.mouse("mouseMoved", (x0 + (x1 - x0) * f64::from(i) / 4.0, y), true);
    }
    page.mouse("mouseReleased", (x1, y), false);
    page.wait_for(
        &format!("millPlots.vertical.scales.x.max < {:?}", t[t.len() / 2]),
        std::time::Duration::from_secs(10),
    );
    let [zmin, zmax, ..] = geometry(&mut page);
    // To a pixel and a half of the whole run's axis, where the drag was drawn.
    let px = (max - min) / width;
    assert!(
        (zmin - t[k0]).abs() < 1.5 * px && (zmax - t[k1]).abs() < 1.5 * px,
        "zoomed to {zmin}..{zmax}, dragged {}..{}",
        t[k0],
        t[k1]
    );
    let range = page.eval("document.getElementById('range-vertical').textContent");
    assert!(range.as_str().unwrap().starts_with(&format!("Showing t = {zmin:.4} s to {zmax:.4} s:")), "{range}");
    // The cursor at row k's time: the legend reads row k of both traces.
    let xk = pixel(&mut page, t[k]);
    page.mouse("mouseMoved", (xk, y), false);
    let read = page.eval(&format!(
        "(() => {{ const u = millPlots.vertical, i = u.cursor.idx; return {{ i, exact: \
         [u.data[0][i] === {:?}, u.data[1][i] === {:?}, u.data[2][i] === {:?}], \
         legend: [...u.root.querySelectorAll('.u-legend .u-value')].map((e) => e.textContent) }}; }})()",
        t[k],
        1e3 * y_off[k],
        1e3 * y_on[k]
    ));
    assert_eq!(read["i"], k, "{read}");
    assert_eq!(read["exact"], serde_json::json!([true, true, true]), "the plotted numbers are the trace's: {read}");
    let legend: Vec<&str> = read["legend"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(legend[0], format!("{:.4} s", t[k]), "{legend:?}");
    for (text, y_m) in legend[1..].iter().zip([y_off[k], y_on[k]]) {
        let (shown, mm) = (text.parse::<f64>().unwrap(), 1e3 * y_m);
        assert!((shown - mm).abs() <= 5e-6 * mm.abs(), "legend {text} for {mm} mm");
    }
    // A double-click: the whole run again.
    page.double_click((xk, y));
    page.wait_for(
        &format!("millPlots.vertical.scales.x.max === {:?}", t[t.len() - 1]),
        std::time::Duration::from_secs(10),
    );
    assert_eq!(geometry(&mut page)[..2], [min, max]);
    assert!(page.console.is_empty(), "console: {:#?}", page.console);
}
