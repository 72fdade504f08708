// Local metres (x east, y north of the home point) to WGS-84 latitude and longitude.
//
// The same East-North-Up conversion as the service's (protocols.mavlink.geodesy, pymap3d),
// with no flat-earth shortcut: the point on the home's tangent plane goes to Earth-centred
// coordinates, then to latitude and longitude on the ellipsoid (a fixed-point iteration
// that converges to well under a millimetre in a few steps near the surface).

const A = 6378137.0; // WGS-84 semi-major axis, m
const F = 1 / 298.257223563; // WGS-84 flattening
const E2 = F * (2 - F); // first eccentricity squared
const DEG = 180 / Math.PI;
const ITERATIONS = 6;

/** The home of a run ({lat, lon, alt}) or of a scenario ({latitude_deg, ...}) as {lat, lon, alt}. */
export function homeOf(home) {
  if ("lat" in home) return { lat: home.lat, lon: home.lon, alt: home.alt ?? 0 };
  return { lat: home.latitude_deg, lon: home.longitude_deg, alt: home.altitude_m ?? 0 };
}

/** {lat, lon} in degrees of the point `x` m east and `y` m north of `home` ({lat, lon, alt}), on its tangent plane. */
export function localToLatLon(x, y, home) {
  const phi = home.lat / DEG;
  const lambda = home.lon / DEG;
  const [sp, cp, sl, cl] = [Math.sin(phi), Math.cos(phi), Math.sin(lambda), Math.cos(lambda)];
  const n0 = A / Math.sqrt(1 - E2 * sp * sp);
  const X = (n0 + home.alt) * cp * cl - sl * x - sp * cl * y;
  const Y = (n0 + home.alt) * cp * sl + cl * x - sp * sl * y;
  const Z = (n0 * (1 - E2) + home.alt) * sp + cp * y;
  const p = Math.hypot(X, Y);
  let lat = Math.atan2(Z, p * (1 - E2));
  for (let k = 0; k < ITERATIONS; k += 1) {
    const n = A / Math.sqrt(1 - E2 * Math.sin(lat) ** 2);
    const h = p / Math.cos(lat) - n;
    lat = Math.atan2(Z, p * (1 - (E2 * n) / (n + h)));
  }
  return { lat: lat * DEG, lon: Math.atan2(Y, X) * DEG };
}

/** "38.291234° N, 122.456789° W" */
export function formatLatLon({ lat, lon }) {
  const ns = lat >= 0 ? "N" : "S";
  const ew = lon >= 0 ? "E" : "W";
  return `${Math.abs(lat).toFixed(6)}° ${ns}, ${Math.abs(lon).toFixed(6)}° ${ew}`;
}
