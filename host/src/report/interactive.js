// The report's interactive time plots (host/src/report/interactive.rs):
// each drawn with uPlot from the data in #mill-plot-data, on the time axis
// they share. Drag selects a time span to zoom in on (x only: the values
// re-range to what is shown), a double-click shows the whole run, and the
// legend reads every curve at the cursor's row. When every plot is drawn
// the body's data-plots is "ready" and window.millPlots holds them by id
// (what a test drives).
(() => {
  "use strict";
  const data = JSON.parse(document.getElementById("mill-plot-data").textContent);
  const t = data.t;
  // Decimals enough to tell two rows' times apart.
  const dt = t.length > 1 ? (t[t.length - 1] - t[0]) / (t.length - 1) : 1;
  // (A slack of 1e-9 decade: the mean step of 1e-4 s is 1e-4 give or take an ulp.)
  const decimals = Math.min(9, Math.max(0, Math.ceil(-Math.log10(dt) - 1e-9)));
  const seconds = (v) => (v == null ? "—" : v.toFixed(decimals) + " s");
  // Six significant digits read well; the plotted value keeps all of its own.
  const reading = (v) => (v == null ? "—" : v.toPrecision(6));
  // Tick labels with the decimals their step needs (uPlot's own stop at
  // three: a motion of 0.4 µm in µm would read 0, 0, 0), scientific past
  // six decimals with the digits that tell the ticks apart (a zoom into
  // 4 ms at t = 0.1 s steps by 2.5e-4 s: 0.10025, not 1.00e-1 again).
  const ticks = (u, splits, axis, space, step) => {
    let d = 0;
    while (d < 20 && Math.abs(step * 10 ** d - Math.round(step * 10 ** d)) > 1e-6 * step * 10 ** d) d++;
    const largest = Math.max(...splits.map(Math.abs));
    const exponent = largest > 0 ? Math.floor(Math.log10(largest)) : 0;
    return splits.map((v) => {
      const at = Math.abs(v) < 1e-9 * step ? 0 : v;
      if (at === 0) return "0";
      return d <= 6 ? at.toFixed(d) : at.toExponential(Math.min(20, Math.max(1, d + exponent)));
    });
  };
  const plots = {};

  const limitLines = (limits) => (u) => {
    const ctx = u.ctx;
    const { min, max } = u.scales.y;
    ctx.save();
    ctx.strokeStyle = "#8c564b";
    ctx.lineWidth = 1.5 * devicePixelRatio;
    ctx.setLineDash([8 * devicePixelRatio, 6 * devicePixelRatio]);
    for (const l of limits) {
      for (const level of l.levels) {
        if (level < min || level > max) continue;
        const y = u.valToPos(level, "y", true);
        ctx.beginPath();
        ctx.moveTo(u.bbox.left, y);
        ctx.lineTo(u.bbox.left + u.bbox.width, y);
        ctx.stroke();
      }
    }
    ctx.restore();
  };

  const showRange = (id) => (u, key) => {
    if (key !== "x") return;
    const { min, max } = u.scales.x;
    const whole = min <= t[0] && max >= t[t.length - 1];
    document.getElementById("range-" + id).textContent =
      "Showing t = " + seconds(min) + " to " + seconds(max) +
      (whole ? " (the whole run): drag across the plot to zoom in on a span." : ": double-click the plot to see the whole run.");
  };

  for (const p of data.plots) {
    const host = document.getElementById("plot-" + p.id);
    const notes = p.limits.map((l) => "Dashed: " + l.label + " (drawn where it falls in the view).");
    if (data.step > 1) {
      notes.push("Every " + data.step + "th row of the traces (" + t.length + " rows drawn).");
    }
    document.getElementById("note-" + p.id).textContent = notes.join(" ");
    const opts = {
      title: p.title,
      width: Math.max(300, host.clientWidth),
      height: 360,
      // Time as is, not a date; the whole run from its first row's time to its last's, not rounded.
      scales: { x: { time: false, range: (u, min, max) => [min, max] } },
      axes: [{ label: p.x, values: ticks }, { label: p.y, values: ticks, size: 80 }],
      series: [
        { label: "t", value: (u, v) => seconds(v) },
        ...p.series.map((s) => ({ label: s.label, stroke: s.color, width: 1.5, value: (u, v) => reading(v) })),
      ],
      cursor: { drag: { x: true, y: false } },
      hooks: { draw: [limitLines(p.limits)], setScale: [showRange(p.id)] },
    };
    const u = new uPlot(opts, [t, ...p.series.map((s) => s.values)], host);
    showRange(p.id)(u, "x");
    plots[p.id] = u;
  }
  addEventListener("resize", () => {
    for (const [id, u] of Object.entries(plots)) {
      u.setSize({ width: Math.max(300, document.getElementById("plot-" + id).clientWidth), height: 360 });
    }
  });
  window.millPlots = plots;
  document.body.dataset.plots = "ready";
})();
