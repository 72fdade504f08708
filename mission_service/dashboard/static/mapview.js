// The map: a grid layer (uncertainty, smoke or EID) with an optional smoke overlay, the
// fires, and each drone's trail, planned path and position, drawn on a canvas in local
// metres (x east, y north; the south-west corner at the bottom left).

const STOPS = {
  // matplotlib's colormaps sampled at 9 points, the ones the service's PNG pictures use
  viridis: [[68, 1, 84], [71, 45, 123], [59, 82, 139], [44, 114, 142], [33, 145, 140],
    [40, 174, 128], [94, 201, 98], [173, 220, 48], [253, 231, 37]],
  magma: [[0, 0, 4], [29, 17, 71], [81, 18, 124], [131, 38, 129], [183, 55, 121],
    [231, 82, 99], [252, 137, 97], [254, 196, 136], [252, 253, 191]],
};
const MAX_HEIGHT = 0.75;
const SMOKE_RGB = [225, 225, 225];
const SMOKE_MAX_ALPHA = 190;
export const DRONE_COLOURS = ["#4cc9f0", "#f72585", "#b8f35b", "#ffd166", "#c77dff",
  "#06d6a0", "#ff9f1c", "#a0c4ff", "#ff70a6", "#e9ff70"];

function lookupTable(stops) {
  const table = new Uint8ClampedArray(256 * 3);
  for (let k = 0; k < 256; k += 1) {
    const at = (k / 255) * (stops.length - 1);
    const i = Math.min(Math.floor(at), stops.length - 2);
    const f = at - i;
    for (let c = 0; c < 3; c += 1) table[k * 3 + c] = stops[i][c] * (1 - f) + stops[i + 1][c] * f;
  }
  return table;
}
const TABLES = Object.fromEntries(Object.entries(STOPS).map(([name, stops]) => [name, lookupTable(stops)]));

/** The grid ({shape: [ny, nx], values} indexed [y, x], row 0 south) as a canvas of nx x ny pixels, north up. */
function gridCanvas({ shape: [ny, nx], values }, paint) {
  const canvas = document.createElement("canvas");
  canvas.width = nx;
  canvas.height = ny;
  const context = canvas.getContext("2d");
  const image = context.createImageData(nx, ny);
  const peak = values.reduce((m, v) => Math.max(m, v), 0);
  for (let j = 0; j < ny; j += 1) {
    const row = (ny - 1 - j) * nx;
    for (let i = 0; i < nx; i += 1) {
      const scaled = peak > 0 ? values[j * nx + i] / peak : 0;
      paint(image.data, (row + i) * 4, Math.round(scaled * 255));
    }
  }
  context.putImageData(image, 0, 0);
  return canvas;
}

function colourPainter(colormap) {
  const table = TABLES[colormap];
  return (data, at, k) => {
    data[at] = table[k * 3];
    data[at + 1] = table[k * 3 + 1];
    data[at + 2] = table[k * 3 + 2];
    data[at + 3] = 255;
  };
}

function smokePainter(data, at, k) {
  [data[at], data[at + 1], data[at + 2]] = SMOKE_RGB;
  data[at + 3] = (k * SMOKE_MAX_ALPHA) / 255;
}

export class MapView {
  constructor(canvas) {
    this.canvas = canvas;
    this.extent = [100, 100];
    this.grid = null;
    this.colormap = null;
    this.base = null;
    this.smoke = null;
    this.overlay = null;
    this.fires = [];
    this.drones = [];
    new ResizeObserver(() => this.draw()).observe(canvas.parentElement);
    window.addEventListener("resize", () => this.draw());
  }

  setExtent(extent) {
    this.extent = extent;
  }

  /** The layer grid and its colormap (a name of STOPS); null clears it. */
  setLayer(grid, colormap) {
    if (grid === this.grid && colormap === this.colormap) return;
    this.grid = grid;
    this.colormap = colormap;
    this.base = grid && gridCanvas(grid, colourPainter(colormap));
  }

  /** A smoke grid drawn translucent over the layer; null removes it. */
  setOverlay(grid) {
    if (grid === this.smoke) return;
    this.smoke = grid;
    this.overlay = grid && gridCanvas(grid, smokePainter);
  }

  setFires(fires) {
    this.fires = fires;
  }

  /** Drones: [{id, state, position, trail, plan, colour}]. */
  setDrones(drones) {
    this.drones = drones;
  }

  /** Local metres {x, y} under a pointer event, or null outside the map. */
  pointAt(event) {
    const rect = this.canvas.getBoundingClientRect();
    const u = (event.clientX - rect.left) / rect.width;
    const v = (event.clientY - rect.top) / rect.height;
    if (!(u >= 0 && u <= 1 && v >= 0 && v <= 1)) return null;
    return { x: u * this.extent[0], y: (1 - v) * this.extent[1] };
  }

  /** The layer's value at local metres (x, y), or null without a layer. */
  valueAt(x, y) {
    if (!this.grid) return null;
    const [ny, nx] = this.grid.shape;
    const i = Math.min(Math.floor((x / this.extent[0]) * nx), nx - 1);
    const j = Math.min(Math.floor((y / this.extent[1]) * ny), ny - 1);
    return this.grid.values[j * nx + i];
  }

  draw() {
    const { canvas, extent: [lx, ly] } = this;
    // as wide as its frame, no taller than MAX_HEIGHT of the window, in the extent's proportions
    const cssWidth = Math.min(canvas.parentElement.clientWidth, (window.innerHeight * MAX_HEIGHT * lx) / ly);
    canvas.style.width = `${cssWidth}px`;
    canvas.style.height = `${(cssWidth * ly) / lx}px`;
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(cssWidth * ratio));
    const height = Math.max(1, Math.round((width * ly) / lx));
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
    const context = canvas.getContext("2d");
    context.clearRect(0, 0, width, height);
    context.imageSmoothingEnabled = false;
    if (this.base) context.drawImage(this.base, 0, 0, width, height);
    context.imageSmoothingEnabled = true;
    if (this.overlay) context.drawImage(this.overlay, 0, 0, width, height);
    const px = ([x, y]) => [(x / lx) * width, height - (y / ly) * height];
    for (const fire of this.fires) this.drawFire(context, px([fire.x, fire.y]), ratio);
    for (const drone of this.drones) this.drawDrone(context, drone, px, ratio);
  }

  drawFire(context, [x, y], ratio) {
    const r = 6 * ratio;
    context.beginPath();
    context.moveTo(x, y - r);
    context.lineTo(x + r * 0.87, y + r * 0.5);
    context.lineTo(x - r * 0.87, y + r * 0.5);
    context.closePath();
    context.fillStyle = "#ff4d00";
    context.strokeStyle = "#200";
    context.lineWidth = ratio;
    context.fill();
    context.stroke();
  }

  drawDrone(context, drone, px, ratio) {
    const path = (points) => {
      context.beginPath();
      points.forEach((point, k) => (k ? context.lineTo(...px(point)) : context.moveTo(...px(point))));
      context.stroke();
    };
    context.strokeStyle = drone.colour;
    if (drone.trail.length > 1) {
      context.lineWidth = 2 * ratio;
      context.setLineDash([]);
      path(drone.trail);
    }
    if (drone.plan.length > 1 && drone.state !== "lost") {
      context.lineWidth = 1.25 * ratio;
      context.setLineDash([5 * ratio, 4 * ratio]);
      path(drone.plan);
      context.setLineDash([]);
    }
    const at = drone.position ?? drone.trail.at(-1);
    if (!at) return;
    const [x, y] = px(at);
    const r = 5.5 * ratio;
    context.lineWidth = 1.5 * ratio;
    if (drone.state === "lost") {
      context.strokeStyle = "#ff5d5d";
      context.lineWidth = 3 * ratio;
      context.beginPath();
      context.moveTo(x - r, y - r);
      context.lineTo(x + r, y + r);
      context.moveTo(x + r, y - r);
      context.lineTo(x - r, y + r);
      context.stroke();
    } else {
      context.beginPath();
      context.arc(x, y, r, 0, 2 * Math.PI);
      context.fillStyle = drone.colour;
      if (drone.state !== "landed") context.fill();
      context.strokeStyle = "#fff";
      context.stroke();
    }
    context.font = `${11 * ratio}px system-ui, sans-serif`;
    context.fillStyle = drone.state === "lost" ? "#ff5d5d" : "#fff";
    context.fillText(drone.state === "lost" ? `${drone.id} lost` : String(drone.id), x + r + 2 * ratio, y - r);
  }
}
