// The chart of total uncertainty (sum of V) over sim time: a line through the run's points.

const MARGIN = { left: 58, right: 12, top: 10, bottom: 30 };
const TICKS = 4;

function label(value) {
  if (value === 0) return "0";
  return Math.abs(value) >= 1000 || Math.abs(value) < 0.01 ? value.toExponential(1) : String(Number(value.toPrecision(3)));
}

export class Chart {
  constructor(canvas) {
    this.canvas = canvas;
    this.series = [];
    this.tFinal = 0;
    this.initial = 0;
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** Points [[t_s, total], ...] in time order, the run's duration and its initial total. */
  set(series, tFinal, initial) {
    this.series = series;
    this.tFinal = tFinal;
    this.initial = initial;
  }

  draw() {
    const { canvas } = this;
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(canvas.clientWidth * ratio));
    const height = Math.max(1, Math.round(canvas.clientHeight * ratio));
    canvas.width = width;
    canvas.height = height;
    const context = canvas.getContext("2d");
    context.clearRect(0, 0, width, height);
    const style = getComputedStyle(document.documentElement);
    const muted = style.getPropertyValue("--muted");
    const line = style.getPropertyValue("--line");
    const accent = style.getPropertyValue("--accent");
    const left = MARGIN.left * ratio;
    const right = width - MARGIN.right * ratio;
    const top = MARGIN.top * ratio;
    const bottom = height - MARGIN.bottom * ratio;
    const tMax = Math.max(this.tFinal, this.series.at(-1)?.[0] ?? 0, 1);
    const yMax = Math.max(this.initial, ...this.series.map(([, v]) => v), 1e-12) * 1.05;
    const px = (t, v) => [left + (t / tMax) * (right - left), bottom - (v / yMax) * (bottom - top)];

    context.font = `${11 * ratio}px system-ui, sans-serif`;
    context.lineWidth = ratio;
    for (let k = 0; k <= TICKS; k += 1) {
      const [, y] = px(0, (yMax * k) / TICKS);
      const [x] = px((tMax * k) / TICKS, 0);
      context.strokeStyle = line;
      context.beginPath();
      context.moveTo(left, y);
      context.lineTo(right, y);
      context.stroke();
      context.fillStyle = muted;
      context.textAlign = "right";
      context.textBaseline = "middle";
      context.fillText(label((yMax * k) / TICKS), left - 6 * ratio, y);
      context.textAlign = "center";
      context.textBaseline = "top";
      context.fillText(label((tMax * k) / TICKS), x, bottom + 6 * ratio);
    }
    context.textAlign = "right";
    context.fillText("sim time, s", right, bottom + 17 * ratio);

    if (!this.series.length) return;
    context.strokeStyle = accent;
    context.fillStyle = accent;
    context.lineWidth = 2 * ratio;
    context.beginPath();
    this.series.forEach(([t, v], k) => (k ? context.lineTo(...px(t, v)) : context.moveTo(...px(t, v))));
    context.stroke();
    for (const [t, v] of this.series) {
      const [x, y] = px(t, v);
      context.beginPath();
      context.arc(x, y, 2.5 * ratio, 0, 2 * Math.PI);
      context.fill();
    }
  }
}
