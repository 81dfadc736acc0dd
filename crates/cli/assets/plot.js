// Line plots on uPlot: fast enough for 100k-sample records, with wheel zoom about the
// cursor, shift-drag to pan, drag to zoom a box and double-click to reset.
import uPlot from "/assets/vendor/uplot/uPlot.esm.js";

const PALETTE = ["#222", "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];

/// Zoom on the x axis with the wheel, about the cursor; pan with shift-drag.
function wheelAndPan() {
  return {
    hooks: {
      ready(u) {
        const over = u.over;
        over.addEventListener("wheel", (e) => {
          e.preventDefault();
          const { min, max } = u.scales.x;
          const at = u.posToVal(e.offsetX, "x");
          const factor = e.deltaY < 0 ? 0.8 : 1.25;
          u.setScale("x", { min: at - (at - min) * factor, max: at + (max - at) * factor });
        }, { passive: false });
        over.addEventListener("mousedown", (e) => {
          if (!e.shiftKey) return;
          e.stopPropagation();
          const start = e.clientX, { min, max } = u.scales.x;
          const perPx = (max - min) / u.bbox.width * devicePixelRatio;
          const move = (m) => {
            const dx = (m.clientX - start) * perPx;
            u.setScale("x", { min: min - dx, max: max - dx });
          };
          const up = () => { removeEventListener("mousemove", move); removeEventListener("mouseup", up); };
          addEventListener("mousemove", move);
          addEventListener("mouseup", up);
        }, true);
      },
    },
  };
}

/// Tick labels of a log axis: 1e-5 rather than 0.
const powers = (u, ticks) => ticks.map((v) => (v == null ? "" : v >= 0.01 && v < 1e4 ? String(+v.toPrecision(3)) : v.toExponential(0)));

/// Draws lines `series` ([{label, y}]) over `x` into `el`, replacing what was there.
export function linePlot(el, x, series, { xlabel = "", ylabel = "", logx = false, logy = false, height = 260 } = {}) {
  el.innerHTML = "";
  const width = Math.max(300, el.clientWidth || 800);
  const opts = {
    width, height,
    plugins: [wheelAndPan()],
    scales: { x: { time: false, distr: logx ? 3 : 1 }, y: { distr: logy ? 3 : 1 } },
    axes: [
      { label: xlabel, values: logx ? powers : undefined },
      { label: ylabel, size: 70, values: logy ? powers : undefined },
    ],
    series: [{ label: xlabel }, ...series.map((s, i) => ({
      label: s.label, stroke: s.color || PALETTE[i % PALETTE.length], width: 1, spanGaps: false,
    }))],
    cursor: { drag: { x: true, y: false } },
  };
  const plot = new uPlot(opts, [x, ...series.map((s) => s.y)], el);
  new ResizeObserver(() => plot.setSize({ width: Math.max(300, el.clientWidth), height })).observe(el);
  return plot;
}

/// Sample times of `n` samples at `fs` Hz.
export function times(n, fs) {
  const t = new Float64Array(n);
  for (let i = 0; i < n; i++) t[i] = i / fs;
  return t;
}
